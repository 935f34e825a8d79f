"""The nodes' ROS 2 parameters from real rclpy (issue 24, item 1): rclpy's AsyncParameterClient
lists, gets and describes them; the supervisor's thresholds can be set while the suite waits for
its first slot, and take effect from then on; bad values are refused with the reason.

scripts/pytest runs this in a private network namespace with only loopback.
"""

import csv
import os
import subprocess
import time
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rcl_interfaces.msg import ParameterEvent, ParameterType  # noqa: E402

from wncs_msgs.msg import FaultAlarm  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: A 12 mm bias on tank 1's level from period 100: above a 5 mm threshold, below the 20 mm one.
FAULTS = ("faults:\n  - {name: bias1, topic: /tank1/level, channel: tank1.sensor, kind: bias,"
          " magnitude: 0.012, start_slot: 2400, end_slot: 14400}\n")


def launch_file(tmp, threshold):
    faults = tmp / "faults.yaml"
    faults.write_text(FAULTS)
    f = tmp / f"launch_{threshold}.yaml"
    f.write_text(
        "launch:\n"
        f"  scenario: {ROOT / 'params' / 'scenarios' / 'fault_free.yaml'}\n"
        "  mode: lockstep\n"
        "  periods: 600\n"
        f"  supervisor: {{sensor_threshold: {threshold}, actuator_threshold: 1.0e-5, persistence_s: 2.0}}\n"
        f"  fault_injector: {{topics: [/tank1/level], faults: {faults}}}\n")
    return f


def wait(node, future, seconds=10):
    end = time.monotonic() + seconds
    while not future.done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    assert future.done(), "no answer in time"
    return future.result()


def run(tmp, threshold, probe):
    """The suite of `launch_file(threshold)` with `probe(node)` called once the supervisor's
    parameters are served, before the first slot; the alarms it raised, the launcher's log
    and the run's trace."""
    out = tmp / f"out_{threshold}"
    rclpy.init()
    node = rclpy.create_node("wncs_param_probe")
    alarms = []
    node.create_subscription(FaultAlarm, "/supervisor/alarm", alarms.append, LATCHED)
    suite = subprocess.Popen(
        [str(NODE_EXE), "launch", str(launch_file(tmp, threshold)), "--out", str(out), "--start-delay", "25"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, "ROS_DISTRO": "kilted"})
    try:
        probe(node)
        log = suite.communicate(timeout=240)[0]
        end = time.monotonic() + 2
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        if suite.poll() is None:
            suite.kill()
            suite.communicate()
        node.destroy_node()
        rclpy.shutdown()
    assert suite.returncode == 0, log
    with open(out / "trace.csv") as f:
        trace = list(csv.DictReader(f))
    return [(a.slot, a.channel, a.state, a.threshold) for a in alarms], log, trace


def test_list_get_describe_and_set_the_supervisors_parameters(tmp_path):
    assert sorted(os.listdir("/sys/class/net")) == ["lo"], "run through scripts/pytest (private netns)"
    seen = {}

    def probe(node):
        sup = AsyncParameterClient(node, "supervisor")
        assert sup.wait_for_services(timeout_sec=20), "the supervisor's parameter services"
        names = set(wait(node, sup.list_parameters()).result.names)
        assert {"sensor_threshold", "actuator_threshold", "persistence_s", "run_id", "use_sim_time"} <= names
        values = wait(node, sup.get_parameters(["sensor_threshold", "actuator_threshold", "persistence_s"])).values
        assert [v.double_value for v in values] == [0.02, 1.0e-5, 2.0]
        described = {d.name: d for d in wait(node, sup.describe_parameters(sorted(names))).descriptors}
        s = described["sensor_threshold"]
        assert s.type == ParameterType.PARAMETER_DOUBLE and not s.read_only and "m)" in s.description
        assert s.floating_point_range[0].from_value == 0.0
        assert described["run_id"].read_only
        # Refused, with the reason: out of range, of another type, read-only.
        for p, reason in ((Parameter("sensor_threshold", value=-0.01), "must be in [0,"),
                          (Parameter("sensor_threshold", value="low"), "is of type double, not string"),
                          (Parameter("run_id", value="other"), "read-only")):
            r = wait(node, sup.set_parameters([p])).results[0]
            assert not r.successful and reason in r.reason, (p.name, r.reason)
        # Accepted: from the first slot on, the supervisor alarms at 5 mm.
        events = []
        node.create_subscription(ParameterEvent, "/parameter_events", events.append, 100)
        # The supervisor's event writer (volatile; ros2-client's own is latched) is matched.
        end = time.monotonic() + 10
        while time.monotonic() < end and not any(
                i.node_name == "supervisor" and i.qos_profile.durability == DurabilityPolicy.VOLATILE
                for i in node.get_publishers_info_by_topic("/parameter_events")):
            rclpy.spin_once(node, timeout_sec=0.05)
        r = wait(node, sup.set_parameters([Parameter("sensor_threshold", value=0.005)])).results[0]
        assert r.successful, r.reason
        # Announced on /parameter_events, as rclcpp's nodes announce a set.
        end = time.monotonic() + 10
        while time.monotonic() < end and not any(e.node == "/supervisor" for e in events):
            rclpy.spin_once(node, timeout_sec=0.05)
        changed = [(p.name, p.value.double_value) for e in events if e.node == "/supervisor"
                   for p in e.changed_parameters]
        assert changed == [("sensor_threshold", 0.005)], changed
        assert wait(node, sup.get_parameters(["sensor_threshold"])).values[0].double_value == 0.005
        # Every other node declares its settings, read-only.
        clock = AsyncParameterClient(node, "clock")
        assert clock.wait_for_services(timeout_sec=20)
        mode = wait(node, clock.get_parameters(["mode", "periods"])).values
        assert (mode[0].string_value, mode[1].integer_value) == ("lockstep", 600)
        mcu = AsyncParameterClient(node, "mcu")
        assert mcu.wait_for_services(timeout_sec=20)
        names = wait(node, mcu.list_parameters()).result.names
        assert {"estimator", "gamma", "estimator.process_weight", "estimator.horizon"} <= set(names), names
        assert all(d.read_only for d in wait(node, mcu.describe_parameters(names)).descriptors)
        seen["probed"] = True

    alarms, log, trace = run(tmp_path, 0.02, probe)
    assert seen.get("probed")
    assert "parameter sensor_threshold = 0.005 from slot 0 on" in log, log
    # The launch file's 20 mm would raise nothing: the estimate stays below it.
    assert max(abs(float(r["fhat_tank1.sensor"])) for r in trace) < 0.02
    raised = [a for a in alarms if a[1] == "tank1.sensor" and a[2] == FaultAlarm.RAISED]
    assert raised and all(a[3] == 0.005 for a in raised), alarms
    # The same alarms, at the same slots, as a run whose launch file says 5 mm.
    same, _, _ = run(tmp_path, 0.005, lambda node: None)
    assert alarms == same, (alarms, same)
