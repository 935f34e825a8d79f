"""DDS Security seen from outside (issue 22; docs/security.md): a plain rclpy process, which has no
credentials (and whose Fast DDS from the pip wheels has no security plugins), still receives the
monitoring topics of a secured suite (/diagnostics, /fe/mcu/estimate, /supervisor/alarm; from the
nodes' unsecured copies, wncs_nodes::security::mirrored) but never /tank1/level; and a raw capture
of the namespace's loopback during the secured run holds none of the bytes of the levels the tanks
exchanged (the trace's x1..x3, sent on /tank{i}/coupling) in what our participants sent, while the
estimates' bytes are there in the clear; a protected topic's name appears only where DDS Security
1.1 and RustDDS 0.15.1 put it in plaintext (the handshakes' permissions documents, the DCPSTopic
announcements), never in a sample or an endpoint's announcement. The same capture of the unsecured
run finds the names and the levels: the search works.

scripts/pytest runs this in a private network namespace with only loopback (the capture's `lo`).
"""

import csv
import os
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from wncs_msgs.msg import FaultAlarm, FaultEstimate, Measurement  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
SCENARIO = ROOT / "nodes" / "tests" / "data" / "noisy_short.yaml"
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
ETH_P_ALL = 0x0003


class Capture:
    """Every frame on `lo` (an AF_PACKET raw socket, as root) while it runs, concatenated."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
        self.sock.setsockopt(socket.SOL_SOCKET, 33, 64 << 20)  # SO_RCVBUFFORCE: no drops in bursts
        self.sock.bind(("lo", 0))
        self.sock.settimeout(0.2)
        self.frames = []
        self.running = True
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        while self.running:
            try:
                self.frames.append(self.sock.recv(65535))
            except socket.timeout:
                pass

    def stop(self):
        """The frames sent by RustDDS participants (ours): the probe's own Fast DDS participant
        (RTPS vendor id 01.0f) announces its /tank1/level reader in plaintext."""
        self.running = False
        self.thread.join()
        self.sock.close()
        return [f for f in self.frames if rtps_vendor(f) != FAST_DDS]


#: RTPS vendor ids (the two bytes after "RTPS" and the protocol version).
FAST_DDS = b"\x01\x0f"
#: The writers whose messages name protected topics in plaintext, by design or by RustDDS
#: 0.15.1 (docs/security.md, "Limits"): the authentication handshake's (its permissions
#: document lists the topics, signed, not encrypted) and the builtin DCPSTopic announcements.
NAMING_WRITERS = (b"\x00\x02\x01\xc3", b"\x00\x00\x02\xc2")


def rtps_vendor(frame):
    at = frame.find(b"RTPS")
    return frame[at + 6:at + 8] if at >= 0 else None


def keystore(tmp):
    ks = tmp / "ks"
    launch = tmp / "secured.yaml"
    launch.write_text(launch_text("  security:\n    keystore: ks\n"))
    for args in (["create-keystore", str(ks)], ["create-enclaves", str(ks), "--launch", str(launch)]):
        subprocess.run([str(NODE_EXE), "security", *args], check=True, capture_output=True)
    return launch


def launch_text(extra=""):
    return f"launch:\n  scenario: {SCENARIO}\n  mode: lockstep\n  periods: 300\n{extra}"


def probe(launch, out):
    """The suite of `launch` with an unauthenticated rclpy probe attached during the start delay
    and the loopback captured throughout: what the probe got, the capture, the trace."""
    capture = Capture()
    rclpy.init()
    node = rclpy.create_node("wncs_security_probe")
    got = {"estimates": [], "diagnostics": [], "alarms": [], "levels": []}
    node.create_subscription(FaultEstimate, "/fe/mcu/estimate", got["estimates"].append, DEEP)
    node.create_subscription(DiagnosticArray, "/diagnostics", got["diagnostics"].append, DEEP)
    node.create_subscription(FaultAlarm, "/supervisor/alarm", got["alarms"].append, LATCHED)
    node.create_subscription(Measurement, "/tank1/level", got["levels"].append, DEEP)
    suite = subprocess.Popen(
        [str(NODE_EXE), "launch", str(launch), "--out", str(out), "--start-delay", "8"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, "ROS_DISTRO": "kilted"})
    try:
        deadline = time.monotonic() + 180
        while suite.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        if suite.poll() is None:
            suite.kill()
        log = suite.communicate()[0]
        node.destroy_node()
        rclpy.shutdown()
        wire = capture.stop()
    assert suite.returncode == 0, f"suite failed:\n{log}"
    with open(out / "trace.csv") as f:
        trace = list(csv.DictReader(f))
    return got, wire, trace, log


def doubles(trace, columns, every=37):
    """The little-endian bytes (CDR) of the values of `columns`, every `every`-th row."""
    return {struct.pack("<d", float(r[c])) for r in trace[::every] for c in columns if float(r[c]) != 0.0}


LEVELS = ["x1", "x2", "x3"]
ESTIMATES = ["fhat_tank1.sensor", "fhat_tank2.sensor", "fhat_tank3.sensor"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    assert sorted(os.listdir("/sys/class/net")) == ["lo"], "run through scripts/pytest (a private namespace)"
    assert NODE_EXE.exists(), f"{NODE_EXE} missing: build with cargo test --workspace first"
    tmp = tmp_path_factory.mktemp("security")
    plain = tmp / "plain.yaml"
    plain.write_text(launch_text())
    return {"plain": probe(plain, tmp / "plain"), "secured": probe(keystore(tmp), tmp / "secured")}


def test_the_search_finds_plaintext_in_an_unsecured_run(runs):
    got, frames, trace, _ = runs["plain"]
    wire = b"".join(frames)
    assert got["levels"], "the unsecured run's /tank1/level reached rclpy"
    assert b"tank1/level" in wire
    found = [b for b in doubles(trace, LEVELS) if b in wire]
    assert len(found) > 20, len(found)


def test_unauthenticated_rclpy_gets_the_monitoring_topics_only(runs):
    got, _, _, log = runs["secured"]
    assert "[security] enclave /supervisor of " in log, log
    assert len(got["estimates"]) > 100, len(got["estimates"])
    assert len(got["diagnostics"]) >= 5, len(got["diagnostics"])
    assert any(a.state == FaultAlarm.RAISED for a in got["alarms"]), got["alarms"]
    assert got["levels"] == [], f"{len(got['levels'])} /tank1/level samples reached an unauthenticated reader"


def test_no_protected_plaintext_on_the_wire(runs):
    _, frames, trace, _ = runs["secured"]
    wire = b"".join(frames)
    assert len(wire) > 1_000_000, len(wire)
    # The open estimates are in the clear in this very capture: it saw the run.
    assert len([b for b in doubles(trace, ESTIMATES) if b in wire]) > 20
    leaked = [b.hex() for b in doubles(trace, LEVELS) if b in wire]
    assert not leaked, f"{len(leaked)} level values in plaintext: {leaked[:5]}"
    # Names: only in the handshakes and the DCPSTopic announcements, never in a sample, an
    # endpoint's announcement or anything else.
    named = [f for f in frames if b"tank1/level" in f]
    assert named, "the names are in the handshakes' permissions documents"
    rest = b"".join(f for f in frames if not any(w in f for w in NAMING_WRITERS))
    for name in (b"tank1/level", b"tank2/coupling", b"pump1/command", b"tdma/slot", b"fault_injection"):
        assert name not in rest, name
