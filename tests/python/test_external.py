"""An external plant: wncs's estimators on a three-tank that is not wncs's (issue 20, deliverable 2).

A Python process (three_tank_plant.py: Torricelli's physics in numpy on its own clock, levels
published as std_msgs/Float64 at each tank's rate, pumps read from std_msgs/Float64) runs next to
the suite of an external-plant launch file in realtime for 62 s: no tank or pump node, the bridge
`external_plant` samples the plant's level topics at the TDMA instants and sends the PI's commands
to its pump topics. The plant adds +5 cm to tank 2's published level from 20 s to 45 s of the run
(stated in the scenario as the ground truth) and stops publishing tank 3's level from 50 s to 55 s.
"""

import json
import os
import re
import subprocess
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from three_tank_plant import ThreeTankPlant  # noqa: E402
from wncs_msgs.msg import FaultAlarm  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
T_PERIOD = 0.024
BIAS = ("bias", 1, 20.0, 45.0, 0.05)
SILENCE = ("silence", 2, 50.0, 55.0, 0.0)


def external_launch(tmp_path):
    """The shipped external launch file on a scenario that states the bias as its ground truth."""
    scenario = (ROOT / "params/scenarios/external_three_tank.yaml").read_text()
    scenario = scenario.replace("../", f"{ROOT}/params/").replace(
        "  faults: []",
        f"  faults: [{{channel: tank2.sensor, value: 0.05, start_period: {round(20 / T_PERIOD)}, "
        f"end_period: {round(45 / T_PERIOD) - 1}}}]")
    (tmp_path / "scenario.yaml").write_text(scenario)
    launch = (ROOT / "launch_scripts/external_three_tank.yaml").read_text()
    launch = launch.replace("../params/scenarios/external_three_tank.yaml", str(tmp_path / "scenario.yaml"))
    (tmp_path / "launch.yaml").write_text(launch)
    return tmp_path / "launch.yaml"


def test_estimators_on_an_external_python_plant(tmp_path):
    launch = external_launch(tmp_path)
    out = tmp_path / "out"
    rclpy.init()
    plant = ThreeTankPlant(faults=[BIAS, SILENCE])
    probe = rclpy.create_node("wncs_probe_external")
    alarms, diagnostics = [], []
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.create_subscription(FaultAlarm, "/supervisor/alarm", alarms.append, latched)
    probe.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    executor = SingleThreadedExecutor()
    executor.add_node(plant)
    executor.add_node(probe)
    suite = subprocess.Popen([str(NODE_EXE), "launch", str(launch), "--out", str(out), "--start-delay", "3"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             env={**os.environ, "ROS_DISTRO": "kilted"})
    try:
        end = time.monotonic() + 240
        while suite.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.002)
        for _ in range(200):
            executor.spin_once(timeout_sec=0.005)
    finally:
        if suite.poll() is None:
            suite.kill()
        log = suite.communicate()[0]
        published, commands, run_time = plant.published, plant.commands, plant.run_time()
        executor.shutdown()
        plant.destroy_node()
        probe.destroy_node()
        rclpy.shutdown()
    assert suite.returncode == 0, log[-4000:]
    # The loop was closed through the Python process for the whole run.
    assert run_time is not None and run_time > 60, (run_time, log[-2000:])
    assert commands > 2 * 2500 and min(published) > 2000, (commands, published)

    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and summary["ground_truth"] == "stated", summary
    figures = {f["channel"]: f for f in summary["faults"]}
    tank2 = figures["tank2.sensor"]
    assert abs(tank2["estimated_amplitude"] - 0.05) < 0.1 * 0.05, tank2

    # Alarmed on tank 2 within the bias (and its persistence), nowhere else.
    raised = [a for a in alarms if a.state == FaultAlarm.RAISED]
    assert [a.channel for a in raised] == ["tank2.sensor"], [(a.channel, a.slot) for a in raised]
    t_raised = raised[0].slot * 1e-3
    assert 20 < t_raised < 45, t_raised

    # The silent topic was reported (WARN, its lost samples counted) and the run went on.
    ours = [s for a in diagnostics for s in a.status if s.name == "wncs: external sensor /plant/tank3/level"]
    assert any(s.level == DiagnosticStatus.OK for s in ours), "no status of the tank 3 topic"
    stale = [s for s in ours if s.level == DiagnosticStatus.WARN and s.message.startswith("stale")]
    assert stale, [(s.level, s.message) for s in ours]
    lost = max(int(next(v.value for v in s.values if v.key == "samples_lost")) for s in ours)
    assert lost >= 150, lost  # 5 s at 24 ms
    said = re.search(r"samples lost to stale sensor topics: .*/plant/tank3/level (\d+)", log)
    assert said and int(said.group(1)) >= 150, log[-2000:]
