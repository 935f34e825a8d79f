"""rosbag2 interop of `wncs bag` with the pure-Python `rosbags` package (pinned).

A lockstep run of the short busy scenario is recorded by `wncs bag record` (the recorder node
over DDS, in the private network namespace scripts/pytest creates); rosbags opens the bag,
lists topics, types and counts, and deserialises every message with the types registered from
our own .msg files; the recorded estimates are the supervisor's trace.csv values. The other
way round, bags written by rosbags (mcap and sqlite3 storage) are read by `wncs bag info` and
replayed by `wncs bag replay-estimate`.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from wncs_record import WNCS, record_run
from wncs_typestore import typestore

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "nodes" / "tests" / "data" / "noisy_short_launch.yaml"
GOLDEN = ROOT / "tests" / "data" / "golden" / "centralized"
ENV = {**os.environ, "ROS_DISTRO": "kilted", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A lockstep run recorded by `wncs bag record`: (bag dir, supervisor's output dir)."""
    assert sorted(os.listdir("/sys/class/net")) == ["lo"], "run through scripts/pytest (private netns)"
    assert WNCS.exists(), f"{WNCS} missing: build with cargo test --workspace first"
    tmp = tmp_path_factory.mktemp("bag")
    bag, out = tmp / "run", tmp / "out"
    record_run(LAUNCH, bag, out, ENV)
    return bag, out


def test_rosbags_reads_every_message(recorded):
    bag, out = recorded
    store = typestore()
    with AnyReader([bag], default_typestore=store) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics["/fe/mcu/estimate"] == "wncs_msgs/msg/FaultEstimate"
        assert topics["/coordinator1/measurements"] == "wncs_msgs/msg/Measurement"
        assert topics["/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray"
        assert topics["/clock"] == "rosgraph_msgs/msg/Clock"
        counts, estimates = {}, {}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/fe/mcu/estimate":
                estimates[msg.slot] = list(msg.estimate)
    with (out / "trace.csv").open() as f:
        rows = list(csv.DictReader(f))
    # 300 periods of 4 units: one estimate per unit, one command per period.
    assert counts["/fe/mcu/estimate"] == len(rows) == 1200
    assert counts["/mcu/command"] == 300
    assert counts["/tank1/level"] == 900  # tank 1 samples at units 0, 1, 3
    # The recorded estimates are the supervisor's records, in slot order.
    channels = [k[len("fhat_"):] for k in rows[0] if k.startswith("fhat_")]
    recorded_values = [estimates[s] for s in sorted(estimates)]
    for row, est in zip(rows, recorded_values):
        assert [float(row[f"fhat_{c}"]) for c in channels] == est


def test_bag_metadata_and_schemas(recorded):
    bag, _ = recorded
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    by_name = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    est = by_name["/fe/mcu/estimate"]
    assert est["message_count"] == 1200
    assert est["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    fixture = ROOT / "msgs" / "tests" / "data" / "type_hashes.json"
    hashes = json.loads(fixture.read_text())
    assert est["topic_metadata"]["type_description_hash"] == hashes["wncs_msgs/msg/FaultEstimate"]


def test_pymcap_doctor_finds_no_error(recorded):
    bag, _ = recorded
    doctor = Path(sys.executable).with_name("pymcap-cli")
    files = sorted(bag.glob("*.mcap")) + sorted(GOLDEN.glob("*.mcap"))
    assert files
    for f in files:
        r = subprocess.run([str(doctor), "doctor", str(f)], capture_output=True, text=True)
        assert r.returncode == 0, f"{f}: {r.stdout}{r.stderr}"
        assert "error" not in (r.stdout + r.stderr).lower(), f"{f}: {r.stdout}{r.stderr}"


def test_wncs_replays_the_recording_exactly(recorded):
    bag, _ = recorded
    r = subprocess.run([str(WNCS), "bag", "replay-estimate", "--launch", str(LAUNCH), str(bag)],
                       capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reproduces every recorded output" in r.stdout


def rosbags_copy(dst, storage, keep):
    """The golden bag's topics `keep`, deserialised and written again by rosbags; returns the
    number of messages and the estimates by slot."""
    store = typestore()
    n, estimates = 0, {}
    with AnyReader([GOLDEN], default_typestore=store) as reader, Writer(dst, version=9, storage_plugin=storage) as w:
        conns = {}
        for c in reader.connections:
            if c.topic in keep:
                conns[c.id] = w.add_connection(c.topic, c.msgtype, typestore=store)
        for c, t, raw in reader.messages(connections=[c for c in reader.connections if c.topic in keep]):
            msg = reader.deserialize(raw, c.msgtype)
            w.write(conns[c.id], t, store.serialize_cdr(msg, c.msgtype))
            if c.topic == "/fe/mcu/estimate":
                estimates[msg.slot] = list(msg.estimate)
            n += 1
    return n, estimates


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_bag_written_by_rosbags_is_read_and_replayed(tmp_path, storage):
    """The golden bag's estimator topics, rewritten by rosbags, replay exactly in wncs."""
    dst = tmp_path / f"copy_{storage.name.lower()}"
    n, _ = rosbags_copy(dst, storage, ["/coordinator1/measurements", "/fe/mcu/estimate", "/mcu/command"])
    info = subprocess.run([str(WNCS), "bag", "info", str(dst)], capture_output=True, text=True)
    assert info.returncode == 0, info.stderr
    assert f"Messages:          {n}" in info.stdout
    assert "Topic: /fe/mcu/estimate | Type: wncs_msgs/msg/FaultEstimate | Count: 1200" in info.stdout
    r = subprocess.run([str(WNCS), "bag", "replay-estimate", "--launch", str(LAUNCH), str(dst)],
                       capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_wncs_plays_a_bag_written_by_rosbags(tmp_path, storage):
    """`wncs bag play` publishes a rosbags-written bag on DDS, remapped, with /clock: rclpy
    receives every estimate with the recorded values, and sim time from the bag."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from wncs_msgs.msg import FaultEstimate

    dst = tmp_path / f"play_{storage.name.lower()}"
    _, expected = rosbags_copy(dst, storage, ["/fe/mcu/estimate", "/mcu/command"])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("wncs_play_probe", context=ctx)
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        got, clocks = {}, []
        node.create_subscription(FaultEstimate, "/replayed/estimate",
                                 lambda m: got.__setitem__(m.slot, list(m.estimate)), deep)
        node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec + m.clock.nanosec * 1e-9), deep)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        play = subprocess.Popen([str(WNCS), "bag", "play", str(dst), "--topic", "^/fe/", "--remap",
                                 "/fe/mcu/estimate:=/replayed/estimate", "--rate", "4", "--clock", "50",
                                 "--delay", "4"], stderr=subprocess.PIPE, text=True, env=ENV)
        while play.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        end = time.time() + 2
        while time.time() < end and len(got) < len(expected):
            executor.spin_once(timeout_sec=0.05)
        err = play.stderr.read()
        assert play.returncode == 0, err
        assert "/replayed/estimate: 1200 messages" in err
    finally:
        rclpy.shutdown(context=ctx)
    assert got == expected
    # /clock carries the bag's time (the recording's wall clock), increasing.
    assert len(clocks) > 10 and clocks == sorted(clocks)


def test_sigkill_during_recording_loses_under_100_ms(tmp_path):
    """A recorder SIGKILLed while recording tank 1's 1 kHz coupling level (realtime, 1 ms slots) loses at
    most the last 100 ms once `wncs bag recover` has salvaged the bag; a second recorder,
    stopped cleanly, is the reference; the recovered bag opens in rosbags."""
    killed, reference, out = tmp_path / "killed", tmp_path / "reference", tmp_path / "out"
    select = ["--topic", "^/tank1/coupling$"]
    recorders = []
    for bag in (killed, reference):
        p = subprocess.Popen([str(WNCS), "bag", "record", "--launch", str(LAUNCH), "--mode", "realtime",
                              "--out", str(bag), *select], stderr=subprocess.PIPE, text=True, env=ENV)
        assert "recording" in p.stderr.readline()
        recorders.append(p)
    suite = subprocess.Popen([str(WNCS), "launch", str(LAUNCH), "--mode", "realtime", "--out", str(out),
                              "--start-delay", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, env=ENV)
    time.sleep(2 + 3.5)  # the start delay, then 3.5 s of 1 kHz coupling levels
    assert suite.poll() is None, "the run ended before the kill"
    recorders[0].kill()
    t_kill = time.time_ns()
    recorders[0].wait()
    _, err = suite.communicate(timeout=120)
    assert suite.returncode == 0, err[-3000:]
    recorders[1].send_signal(signal.SIGINT)
    recorders[1].communicate(timeout=60)
    assert recorders[1].returncode == 0

    assert not (killed / "metadata.yaml").exists()  # killed before it could write one
    rec = subprocess.run([str(WNCS), "bag", "recover", str(killed)], capture_output=True, text=True)
    assert rec.returncode == 0, rec.stderr
    store = typestore()

    def samples(bag):
        """Receive time by slot of every /tank1/coupling sample (one per 1 ms slot)."""
        with AnyReader([bag], default_typestore=store) as reader:
            conns = [c for c in reader.connections if c.topic == "/tank1/coupling"]
            return {reader.deserialize(raw, c.msgtype).slot: t for c, t, raw in reader.messages(connections=conns)}

    got, ref = samples(killed), samples(reference)
    assert set(got) <= set(ref)
    lost = [t for slot, t in ref.items() if slot not in got and t <= t_kill]
    # The reference saw seconds of samples up to the kill, still flowing when it came
    # (at least 200 Hz over its last 500 ms, so a 100 ms loss window holds 20 samples or more and
    # cannot hide); the killed bag kept most of them. A loaded machine runs the 1 kHz realtime
    # suite slower than 1 kHz (3026 slot ticks in 3.5 s on a quiet machine, 2971 and 1357 on loaded ones, when this test recorded them),
    # so the counts are bounds on the rate, not the nominal 3500.
    before_kill = [t for t in ref.values() if t <= t_kill]
    last_500_ms = [t for t in before_kill if t > t_kill - 500_000_000]
    assert len(before_kill) > 1000 and len(last_500_ms) > 100, (len(before_kill), len(last_500_ms))
    assert len(got) > 0.95 * len(before_kill)
    window_ms = (t_kill - min(lost)) / 1e6 if lost else 0.0
    print(f"SIGKILL at 1 kHz: {len(lost)} of {len(before_kill)} samples lost, "
          f"the oldest {window_ms:.1f} ms before the kill")
    assert window_ms < 100.0
