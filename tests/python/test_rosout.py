"""/rosout as rclpy sees it: every node's log lines with the node's name and their level, and
``--ros-args --log-level`` as in ROS 2 (issue 24, logging).

The suite (target/debug/wncs-node) runs the short busy scenario of nodes/tests/data composed
(one participant) in lockstep with a start delay, three times: at the default INFO, at
``--log-level warn`` and at ``--log-level debug``. Its tank-1 and tank-2 sensor faults raise
alarms, which the supervisor logs at WARN; it logs the files it wrote at INFO and, at DEBUG,
what it is about to write.
"""

import os
import subprocess
import time
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from rcl_interfaces.msg import Log  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
LAUNCH = ROOT / "nodes" / "tests" / "data" / "noisy_short_launch.yaml"
DEBUG, INFO, WARN = 10, 20, 30


def in_private_netns():
    """True inside a namespace whose only interface is lo (what scripts/pytest sets up)."""
    return sorted(os.listdir("/sys/class/net")) == ["lo"]


def rosout_of_a_run(out, ros_args):
    """The /rosout messages rclpy received while the composed suite ran with ``ros_args``."""
    rclpy.init()
    node = rclpy.create_node("wncs_rosout_probe")
    logs = []
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    node.create_subscription(Log, "/rosout", logs.append, qos)
    suite = subprocess.Popen(
        [str(NODE_EXE), "launch", str(LAUNCH), "--composed", "--periods", "600", "--start-delay", "8",
         "--out", str(out)] + ros_args,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, "ROS_DISTRO": "kilted"})
    deadline = time.monotonic() + 120
    while suite.poll() is None and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    if suite.poll() is None:
        suite.kill()
    log = suite.communicate(timeout=30)[0]
    node.destroy_node()
    rclpy.shutdown()
    assert suite.returncode == 0, f"suite failed:\n{log}"
    # rclpy's own node logs nothing here; keep the suite's lines only.
    return [m for m in logs if m.name != "wncs_rosout_probe"], log


def of(logs, node, level):
    return [m.msg for m in logs if m.name.split(".")[-1].endswith(node) and m.level == level]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    if not in_private_netns():
        pytest.fail("run through scripts/pytest: DDS tests need a private network namespace")
    assert NODE_EXE.exists(), f"{NODE_EXE} missing: build with cargo test --workspace first"
    return {
        level: rosout_of_a_run(tmp_path_factory.mktemp(level), args)
        for level, args in [("info", []), ("warn", ["--ros-args", "--log-level", "warn"]),
                            ("debug", ["--ros-args", "--log-level", "debug"])]
    }


def test_alarms_arrive_at_warn_with_the_node_name(runs):
    logs, log = runs["info"]
    raised = of(logs, "supervisor", WARN)
    assert any("tank1.sensor RAISED" in m for m in raised), f"{raised}\n{log}"
    assert any(m.startswith("wrote ") for m in of(logs, "supervisor", INFO)), log
    assert not [m for m in logs if m.level == DEBUG], "DEBUG lines at the default INFO"


def test_log_level_warn_drops_info(runs):
    logs, log = runs["warn"]
    assert any("RAISED" in m for m in of(logs, "supervisor", WARN)), log
    below = [(m.name, m.level, m.msg) for m in logs if m.level < WARN]
    assert not below, below
    assert "wrote " not in log, "the INFO line is gone from stderr too"


def test_log_level_debug_adds_debug(runs):
    logs, log = runs["debug"]
    assert any(m.startswith("writing the results of") for m in of(logs, "supervisor", DEBUG)), log
    assert any("RAISED" in m for m in of(logs, "supervisor", WARN)), log
