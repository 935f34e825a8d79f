"""An external plant: wncs's estimators on a three-tank that is not wncs's (issue 20, deliverables 2-3).

A Python process (three_tank_plant.py: Torricelli's physics in numpy on its own clock, levels
published as std_msgs/Float64 at each tank's rate, pumps read from std_msgs/Float64) runs next to
the suite of an external-plant launch file in realtime for 62 s: no tank or pump node, the bridge
`external_plant` samples the plant's level topics at the TDMA instants and sends the PI's commands
to its pump topics. The plant adds +5 cm to tank 2's published level from 20 s to 45 s of the run
(stated in the scenario as the ground truth) and stops publishing tank 3's level from 50 s to 55 s.
The probe records the plant's five topics as rclpy receives them into rosbag2 bags written by the
Python `rosbags` package (mcap and sqlite3); `wncs estimate --bag` then finds the same fault in each.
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
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from three_tank_plant import ThreeTankPlant  # noqa: E402
from wncs_msgs.msg import Command, FaultAlarm  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
T_PERIOD = 0.024
BIAS = ("bias", 1, 20.0, 45.0, 0.05)
SILENCE = ("silence", 2, 50.0, 55.0, 0.0)
PLANT_TOPICS = [f"/plant/tank{i}/level" for i in (1, 2, 3)] + ["/plant/pump1", "/plant/pump2"]


def write_bag(path, storage, messages, types=None):
    """`messages` [(topic, t_ns, cdr bytes)] as a rosbag2 bag written by rosbags."""
    store = get_typestore(Stores.LATEST)
    with Writer(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, t, raw in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, (types or {}).get(topic, "std_msgs/msg/Float64"), typestore=store)
            w.write(conns[topic], t, raw)


def estimate(bag, launch, out, *extra):
    return subprocess.run([str(NODE_EXE), "estimate", "--bag", str(bag), "--launch", str(launch), "--out", str(out),
                           *extra], capture_output=True, text=True, timeout=120)


def external_launch(tmp_path, bias=BIAS, periods=2600, control=True):
    """The shipped external launch file on a scenario of `periods` that states `bias` as its
    ground truth; `control: false` if not `control`."""
    _, _, start, end, value = bias
    scenario = (ROOT / "params/scenarios/external_three_tank.yaml").read_text()
    scenario = scenario.replace("../", f"{ROOT}/params/").replace(
        "  faults: []",
        f"  faults: [{{channel: tank2.sensor, value: {value}, start_period: {round(start / T_PERIOD)}, "
        f"end_period: {round(end / T_PERIOD) - 1}}}]").replace("periods: 2600", f"periods: {periods}")
    (tmp_path / "scenario.yaml").write_text(scenario)
    launch = (ROOT / "launch_scripts/external_three_tank.yaml").read_text()
    launch = launch.replace("../params/scenarios/external_three_tank.yaml", str(tmp_path / "scenario.yaml"))
    if not control:
        launch = launch.replace("    external:\n", "    external:\n      control: false\n")
    (tmp_path / "launch.yaml").write_text(launch)
    return tmp_path / "launch.yaml"


def run_beside(launch, out, nodes, seconds):
    """The suite of `launch` (3 s start delay) while `nodes` spin in this process, then the
    nodes destroyed and rclpy shut down: its exit code and output."""
    executor = SingleThreadedExecutor()
    for n in nodes:
        executor.add_node(n)
    suite = subprocess.Popen([str(NODE_EXE), "launch", str(launch), "--out", str(out), "--start-delay", "3"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             env={**os.environ, "ROS_DISTRO": "kilted"})
    try:
        end = time.monotonic() + seconds
        while suite.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.002)
        for _ in range(200):
            executor.spin_once(timeout_sec=0.005)
    finally:
        if suite.poll() is None:
            suite.kill()
        log = suite.communicate()[0]
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown()
    return suite.returncode, log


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
    recorded = []
    for t in PLANT_TOPICS:
        probe.create_subscription(Float64, t, lambda raw, t=t: recorded.append((t, time.time_ns(), raw)), 100,
                                  raw=True)
    code, log = run_beside(launch, out, [plant, probe], 240)
    published, commands, run_time = plant.published, plant.commands, plant.run_time()
    assert code == 0, log[-4000:]
    # The loop was closed through the Python process for the whole run.
    assert run_time is not None and run_time > 60, (run_time, log[-2000:])
    # A loaded machine may drop a sample from rclpy's depth-10 queue; no gap of a second may
    # open, and most of the 2 x 2600 commands arrive.
    assert plant.longest_gap < 1.0, (plant.longest_gap, commands)
    assert commands > 0.8 * 2 * 2600 and min(published) > 2000, (commands, published)

    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and summary["ground_truth"] == "stated", summary
    figures = {f["channel"]: f for f in summary["faults"]}
    tank2 = figures["tank2.sensor"]
    print(f"live: tank2.sensor estimated {tank2['estimated_amplitude']:.5f} of 0.05")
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

    # The run as rclpy saw the plant's topics, in rosbags' mcap and sqlite3 bags: the same
    # fault, through wncs estimate --bag. The bag's run starts at its first complete set of
    # levels, before the suite's first command: the stated window moves by that much.
    start = max(min(t for topic, t, _ in recorded if topic == level) for level in PLANT_TOPICS[:3])
    shift = (min(t for topic, t, _ in recorded if topic == "/plant/pump1") - start) * 1e-9
    # The ground truth once on the command line, once in a file.
    truth = tmp_path / "truth.yaml"
    truth.write_text(f"faults: [{{channel: tank2.sensor, value: 0.05, start_s: {20 + shift:.3f}, "
                     f"end_s: {45 + shift:.3f}}}]\n")
    stated = {StoragePlugin.MCAP: ["--fault", f"tank2.sensor=0.05@{20 + shift:.3f}..{45 + shift:.3f}"],
              StoragePlugin.SQLITE3: ["--truth", str(truth)]}
    for storage in (StoragePlugin.MCAP, StoragePlugin.SQLITE3):
        bag = tmp_path / f"bag-{storage.name.lower()}"
        write_bag(bag, storage, recorded)
        r = estimate(bag, launch, tmp_path / f"est-{storage.name.lower()}", *stated[storage])
        assert r.returncode == 0, r.stderr + r.stdout
        offline = json.loads((tmp_path / f"est-{storage.name.lower()}" / "summary.json").read_text())
        assert offline["ground_truth"] == "stated", offline
        tank2 = next(f for f in offline["faults"] if f["channel"] == "tank2.sensor")
        print(f"{storage.name}: tank2.sensor estimated {tank2['estimated_amplitude']:.5f} of 0.05")
        assert abs(tank2["estimated_amplitude"] - 0.05) < 0.1 * 0.05, (storage, tank2)


def test_a_bag_without_a_mapped_topic_or_with_another_type_exits_2(tmp_path):
    """A bag that lacks a topic the launch file maps, or has it with another type: exit 2,
    naming the topic."""
    launch = external_launch(tmp_path)
    store = get_typestore(Stores.LATEST)
    Float = store.types["std_msgs/msg/Float64"]
    Text = store.types["std_msgs/msg/String"]
    cdr = {t: bytes(store.serialize_cdr(Float(data=0.2), "std_msgs/msg/Float64")) for t in PLANT_TOPICS}
    messages = [(t, 10**9 + k * 10**7, cdr[t]) for k in range(300) for t in PLANT_TOPICS]
    missing = [m for m in messages if m[0] != "/plant/tank3/level"]
    write_bag(tmp_path / "missing", StoragePlugin.MCAP, missing)
    r = estimate(tmp_path / "missing", launch, tmp_path / "out1")
    assert r.returncode == 2, r.stderr
    assert "/plant/tank3/level" in r.stderr and "no such topic" in r.stderr, r.stderr
    text = bytes(store.serialize_cdr(Text(data="0.2"), "std_msgs/msg/String"))
    typed = [(t, at, text if t == "/plant/pump2" else raw) for t, at, raw in messages]
    write_bag(tmp_path / "typed", StoragePlugin.SQLITE3, typed, {"/plant/pump2": "std_msgs/msg/String"})
    r = estimate(tmp_path / "typed", launch, tmp_path / "out2")
    assert r.returncode == 2, r.stderr
    assert "/plant/pump2" in r.stderr and "std_msgs/msg/String" in r.stderr, r.stderr


def test_estimators_on_a_python_plant_driven_by_its_own_controller(tmp_path):
    """`control: false`: the Python plant runs its own PI loops and publishes their commands on
    its pump topics; the bridge reads them and hands the estimators the inputs in force at each
    period's start. A +5 cm bias on tank 2's published level from 15 s to 32 s of a 45 s run is
    estimated within 10 % and alarmed, nothing else alarms."""
    bias = ("bias", 1, 15.0, 32.0, 0.05)
    launch = external_launch(tmp_path, bias=bias, periods=round(45 / T_PERIOD), control=False)
    assert "control: false" in launch.read_text()
    out = tmp_path / "out"
    rclpy.init()
    plant = ThreeTankPlant(faults=[bias], controller=True)
    probe = rclpy.create_node("wncs_probe_external_inputs")
    alarms, inputs = [], []
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.create_subscription(FaultAlarm, "/supervisor/alarm", alarms.append, latched)

    def measured(m):
        if not inputs:
            plant.start()
        inputs.append(list(m.values))
    # A sampled topic of the suite: best effort in realtime (DESIGN.md section 4).
    probe.create_subscription(Command, "/external_plant/inputs", measured,
                              QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    code, log = run_beside(launch, out, [plant, probe], 180)
    assert code == 0, log[-4000:]
    # The inputs the estimators took are the Python PI's: they move with the bias (the PI of
    # tank 2 drains it by 5 cm), unlike the suite's own commands.
    assert len(inputs) > 1500, len(inputs)
    early, late = inputs[round(10 / T_PERIOD)][1], inputs[round(30 / T_PERIOD)][1]
    assert late < early - 1e-6, (early, late)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and summary["ground_truth"] == "stated", summary
    tank2 = next(f for f in summary["faults"] if f["channel"] == "tank2.sensor")
    print(f"own controller: tank2.sensor estimated {tank2['estimated_amplitude']:.5f} of 0.05")
    assert abs(tank2["estimated_amplitude"] - 0.05) < 0.1 * 0.05, tank2
    raised = [a for a in alarms if a.state == FaultAlarm.RAISED]
    assert [a.channel for a in raised] == ["tank2.sensor"], [(a.channel, a.slot) for a in raised]
    assert 15 < raised[0].slot * 1e-3 < 32, raised[0].slot
