"""A real rclpy process (Fast DDS, pip wheels, the rosidl-built wncs_msgs) against the Rust suite.

scripts/pytest runs this inside a private network namespace with only loopback, so the DDS
traffic of the test never leaves it. The suite (target/debug/wncs-node, built by the cargo tests
before) runs the short busy scenario of nodes/tests/data in lockstep with a start delay, once
with one process per node, once composed (every node in one process on one participant) and once
composed with intra-process delivery (the nodes hand messages to each other in memory, and to
the probe over DDS because it is a reader of another participant); the probe below attaches during the delay and then checks what DESIGN.md sections 4-5 promise:
every node and topic with its type, the QoS from the schedule, and estimates, diagnostics and
alarms whose values are the run's own records (the supervisor's trace.csv).
"""

import csv
import json
import os
import subprocess
import time
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from wncs_msgs.msg import FaultAlarm, FaultEstimate, Measurement  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
LAUNCH = ROOT / "nodes" / "tests" / "data" / "noisy_short_launch.yaml"
NODES = ["clock", "tank1", "tank2", "tank3", "pump1", "pump2", "coordinator1", "mcu", "supervisor"]
TOPICS = {
    "/tank1/level": "wncs_msgs/msg/Measurement",
    "/tank3/coupling": "wncs_msgs/msg/Measurement",
    "/pump1/flow": "wncs_msgs/msg/Measurement",
    "/pump2/command": "wncs_msgs/msg/Command",
    "/coordinator1/measurements": "wncs_msgs/msg/Measurement",
    "/mcu/command": "wncs_msgs/msg/Command",
    "/fe/mcu/estimate": "wncs_msgs/msg/FaultEstimate",
    "/supervisor/alarm": "wncs_msgs/msg/FaultAlarm",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/tdma/slot": "wncs_msgs/msg/SlotTick",
    "/tdma/ack": "wncs_msgs/msg/SlotAck",
    "/clock": "rosgraph_msgs/msg/Clock",
}
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def in_private_netns():
    """True inside a namespace whose only interface is lo (what scripts/pytest sets up)."""
    return sorted(os.listdir("/sys/class/net")) == ["lo"]


@pytest.fixture(scope="module", params=["processes", "composed", "intra_process"])
def run(request, tmp_path_factory):
    """Starts the suite (one process per node, composed, or composed intra-process), probes it with rclpy while it
    runs; returns what the probe saw. (Until the suite's participants waited for their first announcement,
    nodes/src/context.rs, Fast DDS now and then never discovered one of their first writers, and this ran the
    suite up to three times.)"""
    if not in_private_netns():
        pytest.fail("run through scripts/pytest: DDS tests need a private network namespace")
    assert NODE_EXE.exists(), f"{NODE_EXE} missing: build with cargo test --workspace first"
    return probe(request.param, tmp_path_factory.mktemp("suite"))


def probe(mode, out):
    """One run of the suite in `mode`, probed by rclpy: what the probe saw."""
    rclpy.init()
    node = rclpy.create_node("wncs_probe")
    seen = {"estimates": [], "diagnostics": [], "alarms": [], "levels": 0}
    node.create_subscription(FaultEstimate, "/fe/mcu/estimate", seen["estimates"].append, DEEP)
    node.create_subscription(DiagnosticArray, "/diagnostics", seen["diagnostics"].append, DEEP)
    node.create_subscription(FaultAlarm, "/supervisor/alarm", seen["alarms"].append, LATCHED)
    node.create_subscription(Measurement, "/tank1/level",
                             lambda m: seen.__setitem__("levels", seen["levels"] + 1), DEEP)
    suite = subprocess.Popen(
        # Discovery between Fast DDS and the suite's participants (ten, or one composed)
        # can take seconds: the start delay covers it.
        [str(NODE_EXE), "launch", str(LAUNCH), "--out", str(out), "--start-delay", "12"]
        + {"processes": [], "composed": ["--composed"], "intra_process": ["--intra-process"]}[mode],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "ROS_DISTRO": "kilted"})
    graph = {}
    deadline = time.monotonic() + 120
    while suite.poll() is None and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        topics = dict(node.get_topic_names_and_types())
        if not graph and all(t in topics for t in TOPICS):
            # Everything is up and waiting for the first slot: take the graph now.
            time.sleep(1.0)
            graph["names"] = {n for n, _ in node.get_node_names_and_namespaces()}
            graph["topics"] = dict(node.get_topic_names_and_types())
            graph["qos"] = {t: [i.qos_profile for i in node.get_publishers_info_by_topic(t)]
                            for t in TOPICS}
        if graph and not set(NODES) <= graph["names"]:
            graph["names"] |= {n for n, _ in node.get_node_names_and_namespaces()}
        # A topic is in the list as soon as the probe's own reader is: its writers may come later.
        for t in [t for t in graph.get("qos", {}) if not graph["qos"][t]]:
            graph["qos"][t] = [i.qos_profile for i in node.get_publishers_info_by_topic(t)]
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    log = suite.communicate(timeout=30)[0] if suite.poll() is not None else ""
    if suite.returncode is None:
        suite.kill()
    node.destroy_node()
    rclpy.shutdown()
    assert suite.returncode == 0, f"suite failed:\n{log}"
    with open(out / "trace.csv") as f:
        trace = list(csv.DictReader(f))
    return {**seen, "graph": graph, "trace": trace, "out": out, "log": log, "mode": mode}


def test_every_topic_with_its_type(run):
    g = run["graph"]
    assert g, "the probe never saw the topics:\n" + run["log"]
    for topic, ty in TOPICS.items():
        assert topic in g["topics"], topic
        assert ty in g["topics"][topic], (topic, g["topics"][topic])
    # Every node's endpoints are there (discovery itself works for all nine).
    assert all(g["qos"][t] for t in TOPICS if t not in ("/tdma/ack",)), g["qos"]


def test_the_placement_carries_the_suite(run):
    """Intra-process, the queues carry the suite's messages and the probe's topics are published on
    DDS as well, for it (it is a reader of another participant); otherwise there are no queues."""
    lines = [line for line in run["log"].splitlines() if line.startswith("[launch] intra-process:")]
    if run["mode"] != "intra_process":
        assert lines == [], lines
        return
    # One line per start of the composed process (a start that did not start the run is retried).
    assert lines, run["log"]
    handed, published = [int(w) for w in lines[-1].split() if w.isdigit()][:2]
    # The probe reads every estimate, level and diagnostic: all of them went to DDS as well.
    assert handed > published >= len(run["estimates"]) + run["levels"] > 0, lines[-1]


def test_every_node_name(run):
    assert set(NODES) <= run["graph"]["names"], run["graph"]["names"]


def test_qos_follows_the_schedule(run):
    q = run["graph"]["qos"]
    # lockstep: data topics reliable and volatile; alarms latched; ticks latched.
    for topic in ("/tank1/level", "/coordinator1/measurements", "/fe/mcu/estimate"):
        assert q[topic], topic
        assert all(p.reliability == ReliabilityPolicy.RELIABLE for p in q[topic]), topic
        assert all(p.durability == DurabilityPolicy.VOLATILE for p in q[topic]), topic
    for topic in ("/supervisor/alarm", "/tdma/slot"):
        assert all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in q[topic]), topic
    # The liveliness lease: 3 periods, at least 1 s.
    lease = q["/fe/mcu/estimate"][0].liveliness_lease_duration
    assert abs(lease.nanoseconds - 1_000_000_000) < 1_000, lease


def test_estimates_equal_the_runs_records(run):
    est = {m.slot: m for m in run["estimates"]}
    trace = run["trace"]
    assert len(est) == len(trace) == len(run["estimates"]), (len(est), len(trace))
    t_period, slots_per_period = 0.024, 24
    offsets = {0: 0, 1: 8, 2: 12, 3: 16}  # first slots of units 0..3 (Fig. 3.8)
    worst = 0.0
    for row in trace:
        slot = int(row["k"]) * slots_per_period + offsets[int(row["j"])]
        m = est[slot]
        assert list(m.channels) == ["tank1.sensor", "tank2.sensor", "tank3.sensor"]
        for c, name in enumerate(m.channels):
            worst = max(worst, abs(m.estimate[c] - float(row[f"fhat_{name}"])))
        assert m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 == pytest.approx(slot * 1e-3, abs=1e-9)
    assert worst == 0.0
    assert max(abs(m.estimate[0]) for m in run["estimates"]) > 0.03  # the faults show
    assert t_period * len({r["k"] for r in trace}) == pytest.approx(300 * t_period)


def test_diagnostics_and_alarms(run):
    trace = {(int(r["k"]), int(r["j"])): r for r in run["trace"]}
    diags = [s for a in run["diagnostics"] for s in a.status]
    assert len(diags) >= 6, len(diags)  # once per second of a 7.2 s run
    levels = {s.level for s in diags}
    assert levels <= {DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR}
    assert DiagnosticStatus.WARN in levels  # while the tank1 alarm is raised
    for s in diags:
        values = {kv.key: kv.value for kv in s.values}
        if "slot" not in values:
            continue
        slot = int(values["slot"])
        row = trace[(slot // 24, {0: 0, 8: 1, 12: 2, 16: 3}[slot % 24])]
        for name in ("tank1.sensor", "tank2.sensor", "tank3.sensor"):
            assert values[name] == f"{float(row['fhat_' + name]):.6f}", (slot, name)
    raised = [a for a in run["alarms"] if a.state == FaultAlarm.RAISED]
    assert any(a.channel == "tank1.sensor" for a in raised), run["alarms"]
    first = next(a for a in raised if a.channel == "tank1.sensor")
    # Raised after the persistence (2 s) beyond the threshold, not before the fault (period 40).
    assert first.slot >= 40 * 24 + 2000 and first.threshold == 0.02 and first.persistence_s == 2.0


def test_a_killed_estimator_goes_stale_and_is_reported(tmp_path):
    """SIGKILL the mcu mid-run: the supervisor publishes STALE within the lease (1 s) plus
    a slot of slack, the launcher names the dead node, the other nodes keep running until
    the launcher is stopped, and then every process is gone. On a domain of its own: the killed
    mcu's writers stay in DDS discovery until their lease ends, and a suite started on the domain
    meanwhile would refuse to start beside them (run isolation)."""
    domain = 77
    rclpy.init(domain_id=domain)
    node = rclpy.create_node("wncs_probe_kill")
    diags = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda a: diags.extend((time.monotonic(), s) for s in a.status), DEEP)
    log = open(tmp_path / "launch.log", "w+")
    suite = subprocess.Popen(
        [str(NODE_EXE), "launch", str(LAUNCH), "--periods", "100000", "--keep-going", "--start-delay", "2",
         "--out", str(tmp_path / "out")],
        stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "ROS_DISTRO": "kilted", "ROS_DOMAIN_ID": str(domain)})
    try:
        def spin_until(cond, seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end and not cond():
                rclpy.spin_once(node, timeout_sec=0.05)
            return cond()

        assert spin_until(lambda: any(s.level == DiagnosticStatus.OK for _, s in diags), 60), "never OK"
        children = lambda: subprocess.run(["pgrep", "-P", str(suite.pid)], capture_output=True,
                                          text=True).stdout.split()
        mcu = subprocess.run(["pgrep", "-P", str(suite.pid), "-f", "node mcu "],
                             capture_output=True, text=True).stdout.split()
        assert len(mcu) == 1 and len(children()) == 9, (mcu, children())
        killed = time.monotonic()
        os.kill(int(mcu[0]), 9)
        assert spin_until(lambda: any(s.level == DiagnosticStatus.STALE for _, s in diags), 10), "no STALE"
        stale_at = next(t for t, s in diags if s.level == DiagnosticStatus.STALE)
        assert stale_at - killed < 2.0, stale_at - killed
        time.sleep(1.0)
        assert len(children()) == 8, children()  # the rest is still running
        assert suite.poll() is None
        suite.send_signal(2)  # SIGINT: stop everything
        assert suite.wait(timeout=20) == 1  # a node failed: exit code 1
        assert children() == []
        log.seek(0)
        text = log.read()
        assert "node mcu died" in text, text
        assert "stopping every node" in text, text
        assert "node(s) failed: mcu\n" in text, text  # only the node that died
        # The results so far, marked incomplete; the dead estimator fails the conditions.
        summary = json.loads((tmp_path / "out" / "summary.json").read_text())
        assert summary["complete"] is False and summary["failed_node"] == "mcu", summary
        assert summary["reason"] == "node mcu died", summary
        assert summary["last_period"] > 0, summary
        assert summary["conditions_ok"] is False, summary
        mcu_health = [e for e in summary["estimators"] if e["estimator"] == "mcu"]
        assert mcu_health and mcu_health[0]["went_stale"], summary  # STALE to the end
        assert (tmp_path / "out" / "trace.csv").stat().st_size > 0
    finally:
        if suite.poll() is None:
            suite.kill()
        node.destroy_node()
        rclpy.shutdown()


def test_realtime_qos_offered_to_rclpy():
    """In realtime the sensor topics are offered BestEffort, KeepLast(1), with deadline and
    lifespan = the sensor's T_cyc (DESIGN.md section 4), so an rclpy subscriber with
    qos_profile_sensor_data receives them, and rclpy sees the deadline the schedule gives."""
    code, log, profiles, got = realtime_probe()
    assert code == 0, log
    assert len(profiles) == 3, f"the probe saw the writers of {sorted(profiles)} only"
    level = profiles["/tank1/level"]
    assert level.reliability == ReliabilityPolicy.BEST_EFFORT
    # RTPS durations have 2^-32 s resolution: 8 ms arrives as 7,999,999 ns.
    assert abs(level.deadline.nanoseconds - 8_000_000) < 1_000, level.deadline
    assert abs(level.lifespan.nanoseconds - 8_000_000) < 1_000, level.lifespan
    assert abs(profiles["/tank3/level"].deadline.nanoseconds - 24_000_000) < 1_000
    assert profiles["/fe/mcu/estimate"].reliability == ReliabilityPolicy.RELIABLE
    # 400 periods, tank 1 sampled three times a period: BestEffort on loopback loses little.
    assert len(got) > 0.9 * 1200, len(got)


#: The writers whose realtime QoS the probe reads.
REALTIME_WRITERS = ("/tank1/level", "/tank3/level", "/fe/mcu/estimate")


def realtime_probe():
    """One realtime run probed with qos_profile_sensor_data: (exit code, log, the writers' QoS
    by topic as first seen, the tank-1 levels received)."""
    from rclpy.qos import qos_profile_sensor_data
    rclpy.init()
    node = rclpy.create_node("wncs_probe_rt")
    got = []
    node.create_subscription(Measurement, "/tank1/level", got.append, qos_profile_sensor_data)
    suite = subprocess.Popen(
        # Discovery between Fast DDS and the RustDDS participants on a loopback without
        # multicast can take seconds (a CI run once ended, after an 8 s delay and the 9.6 s
        # run, without the probe having seen the three writers at once): the start delay
        # covers it, and each writer's profile is kept from whenever the probe first sees it.
        [str(NODE_EXE), "launch", str(LAUNCH), "--mode", "realtime", "--periods", "400", "--start-delay", "15"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, "ROS_DISTRO": "kilted"})
    profiles = {}
    try:
        end = time.monotonic() + 90
        while suite.poll() is None and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            for t in REALTIME_WRITERS:
                info = [] if t in profiles else node.get_publishers_info_by_topic(t)
                if info:
                    profiles[t] = info[0].qos_profile
        log = suite.communicate(timeout=30)[0]
    finally:
        if suite.poll() is None:
            suite.kill()
        node.destroy_node()
        rclpy.shutdown()
    return suite.returncode, log, profiles, got
