"""rclpy's node graph of a running suite: every node listed, every time (issue 24, item 4).

A fresh rclpy process (Fast DDS, pip wheels) is up before each suite starts, which is the hard
case: it meets every participant of the suite while that participant is still creating its
endpoints (nodes/src/context.rs, `FIRST_ANNOUNCEMENT`). The suite is ready when its clock has
published the run's roster on /tdma/run; from then on the node list must be complete within 5 s.
The first slot would come 30 s after the start: each suite is stopped (SIGINT) once listed.
scripts/pytest runs this in a private network namespace with only loopback.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from wncs_msgs.msg import RunMembers  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
LAUNCH = ROOT / "nodes" / "tests" / "data" / "noisy_short_launch.yaml"
NODES = {"clock", "tank1", "tank2", "tank3", "pump1", "pump2", "coordinator1", "mcu", "supervisor"}
ROSTER = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
RUNS = 20


def listed_after_ready(out, placement):
    """One suite start probed by a new rclpy process: the seconds from the roster to a complete
    node list (None if it was not complete 5 s after the roster) and the names seen by then."""
    rclpy.init()
    node = rclpy.create_node("wncs_graph_probe")
    rosters = []
    node.create_subscription(RunMembers, "/tdma/run", rosters.append, ROSTER)
    suite = subprocess.Popen(
        [str(NODE_EXE), "launch", str(LAUNCH), "--out", str(out), "--start-delay", "30", *placement],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "ROS_DISTRO": "kilted"})
    try:
        deadline = time.monotonic() + 60
        while not rosters and suite.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert rosters, "no roster on /tdma/run:\n" + (suite.communicate()[0] if suite.poll() is not None else "")
        ready = time.monotonic()
        names = set()
        while time.monotonic() < ready + 5:
            rclpy.spin_once(node, timeout_sec=0.05)
            names = {n for n, ns in node.get_node_names_and_namespaces() if ns == "/"}
            if NODES <= names:
                break
        took = time.monotonic() - ready if NODES <= names else None
        suite.send_signal(signal.SIGINT)
        log = suite.communicate(timeout=30)[0]
        assert suite.returncode == 130, log
        return took, names
    finally:
        if suite.poll() is None:
            suite.kill()
            suite.communicate()
        node.destroy_node()
        rclpy.shutdown()


@pytest.mark.parametrize("placement", [[], ["--composed"]], ids=["processes", "composed"])
def test_every_node_listed_every_time(placement, tmp_path):
    assert sorted(os.listdir("/sys/class/net")) == ["lo"], "run through scripts/pytest (private netns)"
    misses = []
    for i in range(RUNS):
        took, names = listed_after_ready(tmp_path / f"run{i}", placement)
        if took is None:
            misses.append((i, sorted(NODES - names)))
    assert not misses, f"{len(misses)} of {RUNS} runs missed nodes 5 s after ready: {misses}"
