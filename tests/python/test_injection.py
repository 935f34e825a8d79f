"""Topic-level fault injection against the running suite, seen from real rclpy.

1. Every kind acts on its proxied topic exactly and slot-accurately: the probe reads both
   `<topic>_raw` (what the producer sent) and `<topic>` (what the injector forwarded) for a
   lockstep run with one injection of each kind (nodes/tests/data/kinds_faults.yaml).
2. The example tests/python/inject_bias.py sets a +5 cm bias on tank 2's sensor for 120 s of
   plant time in a lockstep run; the estimate reaches it within 5 %, the alarm follows the
   threshold crossing after the persistence, and the score in summary.json matches the events.

Run by scripts/pytest inside a private network namespace.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from wncs_msgs.msg import Command, FaultInjection, Measurement  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
DATA = ROOT / "nodes" / "tests" / "data"
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
FIRST_SLOTS = [0, 8, 12, 16]  # units of the sampling schedule (Fig. 3.8), 24 slots a period


def unit_of(slot):
    within = slot % 24
    return max(j for j, f in enumerate(FIRST_SLOTS) if f <= within)


def key(m):
    return m.apply_from_slot if isinstance(m, Command) else m.slot


def launch(launch_file, out, delay, extra=()):
    return subprocess.Popen(
        [str(NODE_EXE), "launch", str(launch_file), "--out", str(out), "--start-delay", str(delay),
         *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "ROS_DISTRO": "kilted"})


def finish(proc, seconds):
    """The launcher's exit code and output; killed (and failed) if it runs past `seconds`."""
    try:
        log = proc.communicate(timeout=seconds)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        log = proc.communicate()[0]
        pytest.fail(f"the suite did not finish in {seconds} s:\n{log}")
    return proc.returncode, log


def spin_while(node, proc, seconds):
    end = time.monotonic() + seconds
    while proc.poll() is None and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)


def kinds_run(out):
    """One run of kinds_launch.yaml seen by a fresh probe: (seen, unmatched topics, code, log)."""
    rclpy.init()
    node = rclpy.create_node("wncs_probe_kinds")
    seen, subs = {}, []
    topics = {"/tank1/level": Measurement, "/tank2/level": Measurement, "/tank3/level": Measurement,
              "/pump1/command": Command, "/pump2/command": Command}
    for t, ty in topics.items():
        for name in (t, t + "_raw"):
            seen[name] = []
            subs.append(node.create_subscription(ty, name, seen[name].append, DEEP))
    seen["events"] = []
    node.create_subscription(FaultInjection, "/fault_injection/events", seen["events"].append, LATCHED)
    seen["diagnostics"] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", seen["diagnostics"].append, DEEP)
    suite = launch(DATA / "kinds_launch.yaml", out, 22)
    try:
        end = time.monotonic() + 22
        while time.monotonic() < end and not all(s.get_publisher_count() for s in subs):
            rclpy.spin_once(node, timeout_sec=0.05)
        unmatched = [s.topic_name for s in subs if not s.get_publisher_count()]
        spin_while(node, suite, 180)
        code, log = finish(suite, 10)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    return seen, unmatched, code, log


@pytest.fixture(scope="module")
def kinds(tmp_path_factory):
    """The probe must have matched every topic before the first slot. Fast DDS sometimes
    never matches one of the eleventh participant's writers (seen in CI on /tank1/level,
    22 s after start; RustDDS's discovery repair towards Fast DDS is the suspect), so a run
    the probe did not fully see is repeated, up to three times, and reported if it stays."""
    assert NODE_EXE.exists(), f"{NODE_EXE} missing: build with cargo test --workspace first"
    misses = []
    for attempt in range(3):
        out = tmp_path_factory.mktemp(f"kinds{attempt}")
        seen, unmatched, code, log = kinds_run(out)
        assert code == 0, log
        if not unmatched:
            return seen, out
        misses.append(unmatched)
    pytest.fail(f"not matched before the first slot, three runs: {misses}")


def pairs(seen, topic):
    """(raw, forwarded) per slot; forwarded lists every copy in arrival order."""
    raw = {key(m): m for m in seen[topic + "_raw"]}
    fwd = {}
    for m in seen[topic]:
        fwd.setdefault(key(m), []).append(m)
    assert set(raw) == set(fwd), f"{topic}: slots lost or invented by the injector"
    return [(s, raw[s], fwd[s]) for s in sorted(raw)]


def test_value_kinds(kinds):
    seen, _ = kinds
    for s, raw, (fwd, *_) in pairs(seen, "/tank1/level"):
        if 2400 <= s < 4800:
            assert fwd.values[0] == raw.values[0] + 0.05, s  # bias
        elif not 6000 <= s < 6600:
            assert fwd.values[0] == raw.values[0], s
    tank2 = pairs(seen, "/tank2/level")
    for s, raw, (fwd, *_) in tank2:
        if 4800 <= s < 6000:  # drift: a ramp to 2 cm at the window's end
            assert fwd.values[0] == raw.values[0] + 0.02 * (s - 4800) / 1200, s
    stuck = [(s, r, f[0]) for s, r, f in pairs(seen, "/tank3/level") if 3000 <= s < 3600]
    assert len(stuck) > 3 and len({r.values[0] for _, r, _ in stuck}) > 1
    assert all(f.values[0] == stuck[0][1].values[0] for _, _, f in stuck)  # stuck at the first
    noisy = [f[0].values[0] - r.values[0] for s, r, f in pairs(seen, "/tank3/level") if 4800 <= s < 5400]
    assert noisy and all(d != 0.0 and abs(d) < 0.06 for d in noisy)
    for s, raw, (fwd, *_) in pairs(seen, "/pump1/command"):
        expect = raw.values[0] * (1 - 0.5) if 1200 <= s < 3600 else raw.values[0]
        assert fwd.values[0] == expect, s  # loss of effectiveness
    for s, raw, (fwd, *_) in pairs(seen, "/pump2/command"):
        assert fwd.values[0] == (raw.values[0] * 0.9 if 1200 <= s < 2400 else raw.values[0]), s


def test_communication_kinds(kinds):
    seen, _ = kinds
    tank2 = pairs(seen, "/tank2/level")
    for s, raw, (fwd, *_) in tank2:
        if 1200 <= s < 2400:  # drop pattern [1, 0, 0, 1] over the units
            assert list(fwd.valid) == [[1, 0, 0, 1][unit_of(s)] == 0], s
        elif s < 6000:
            assert list(fwd.valid) == [True], s
    dropped = [not f[0].valid[0] for s, _, f in tank2 if 6000 <= s < 7200]
    assert 0.2 < sum(dropped) / len(dropped) < 0.8, dropped  # Bernoulli 0.5
    # Delay by two messages: the values of the message two samples earlier, on time.
    tank1 = pairs(seen, "/tank1/level")
    for n, (s, raw, (fwd, *_)) in enumerate(tank1):
        if 6000 <= s < 6600:
            assert fwd.values[0] == tank1[n - 2][1].values[0], s
    # Duplicate: each command in the window twice.
    for s, raw, fwd in pairs(seen, "/pump2/command"):
        assert len(fwd) == (2 if 3600 <= s < 4800 else 1), s
    # Reorder: every message forwarded once (held at most one cycle when the next sample
    # waits on it, as in this closed loop).
    assert all(len(f) == 1 for s, _, f in pairs(seen, "/tank3/level") if 6000 <= s < 6480)


def test_events_are_the_ground_truth(kinds):
    seen, out = kinds
    act = {e.name: e.slot for e in seen["events"] if e.action == FaultInjection.ACTIVATED}
    deact = {e.name: e.slot for e in seen["events"] if e.action == FaultInjection.DEACTIVATED}
    assert set(act) == {"b", "p", "s", "d", "n", "l", "x", "dup", "dl", "r", "drop"}, act
    for name, start in {"b": 2400, "p": 1200, "l": 1200, "d": 4800}.items():
        assert start <= act[name] < start + 24, (name, act[name])
    assert 4800 <= deact["b"] < 4800 + 24
    summary = json.loads((out / "summary.json").read_text())
    scores = {s["name"]: s for s in summary["injections"]}
    assert scores["b"]["activated_s"] == pytest.approx(act["b"] * 1e-3)
    assert scores["b"]["deactivated_s"] == pytest.approx(deact["b"] * 1e-3)
    # The same scores on /diagnostics, once, at the end of the run.
    (final,) = [s for a in seen["diagnostics"] for s in a.status if s.name == "wncs: fault injection scores"]
    values = {kv.key: kv.value for kv in final.values}
    assert values["false_alarms"] == str(summary["false_alarms"])
    assert values["b.estimated_amplitude"] == f"{scores['b']['estimated_amplitude']:.6f}"
    assert values["b.max_abs_error"] == f"{scores['b']['max_abs_error']:.6f}"


@pytest.mark.parametrize("placement", ["processes", "intra_process"])
def test_rclpy_bias_example(tmp_path, placement):
    """The README's example against a live lockstep run: +5 cm on tank 2 for 120 s. With
    --intra-process the composed nodes hand their messages over in memory, and what crosses to
    rclpy (the injection command in, the events and alarms out) still goes over DDS."""
    out = tmp_path / "live"
    suite = launch(DATA / "live_launch.yaml", out, 8, ["--intra-process"] if placement == "intra_process" else [])
    try:
        example = subprocess.run(
            [sys.executable, str(ROOT / "tests" / "python" / "inject_bias.py"), "--topic", "/tank2/level",
             "--channel", "tank2.sensor", "--bias", "0.05", "--start-slot", "20000", "--slots", "120000",
             "--timeout", "240"],
            capture_output=True, text=True, timeout=300)
    finally:
        code, log = finish(suite, 300)
    assert example.returncode == 0, example.stdout + example.stderr + log
    assert "alarm RAISED tank2.sensor" in example.stdout, example.stdout
    assert code == 0, log
    summary = json.loads((out / "summary.json").read_text())
    (score,) = summary["injections"]
    assert score["name"] == "rclpy_bias" and score["kind"] == "bias"
    # Within 5 % by the end of the window.
    assert abs(score["estimated_amplitude"] - 0.05) < 0.05 * 0.05, score
    # The ground truth of the events: activated at the first tank-2 sample of the window.
    activated = [l for l in example.stdout.splitlines() if l.startswith("event ACTIVATED")]
    slot = int(activated[0].split()[-1])
    assert 20000 <= slot < 20000 + 24 and score["activated_s"] == pytest.approx(slot * 1e-3)
    # The alarm comes the persistence (2 s) after the estimate crosses the threshold (2 cm),
    # within one estimate step.
    import csv
    with open(out / "trace.csv") as f:
        rows = [r for r in csv.DictReader(f) if float(r["t"]) >= slot * 1e-3]
    crossing = next(float(r["t"]) for r in rows if abs(float(r["fhat_tank2.sensor"])) > 0.02)
    raised = [l for l in example.stdout.splitlines() if l.startswith("alarm RAISED tank2.sensor")]
    t_alarm = float(raised[0].split("t = ")[1].split()[0])
    assert 2.0 <= t_alarm - crossing <= 2.0 + 0.025, (crossing, t_alarm)
    assert score["alarm_delay_s"] == pytest.approx(t_alarm - slot * 1e-3, abs=1e-6)
    assert summary["false_alarms"] == 0


def call(node, client, request, timeout=10.0):
    """The response of one service call (failing the test if none comes in `timeout` s)."""
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    assert future.done(), f"{client.srv_name}: no response in {timeout} s"
    return future.result()


def test_services_list_set_clear(tmp_path):
    """The fault injector's services from real rclpy, before the first slot of a lockstep run:
    list shows the fault file's fault, set adds one that then acts on the proxied topic (its
    events and score), clear removes one, a bad set is rejected with the field named."""
    from wncs_msgs.srv import ClearFault, ListFaults, SetFault

    faults = tmp_path / "faults.yaml"
    faults.write_text("faults:\n  - {name: file_b, topic: /tank2/level, channel: tank2.sensor, kind: bias,"
                      " magnitude: 0.03, start_slot: 2400, end_slot: 4800}\n")
    launch_file = tmp_path / "launch.yaml"
    launch_file.write_text(
        "launch:\n"
        f"  scenario: {ROOT / 'params' / 'scenarios' / 'fault_free.yaml'}\n"
        "  mode: lockstep\n"
        "  periods: 500\n"
        "  supervisor: {sensor_threshold: 0.02, actuator_threshold: 1.0e-5, persistence_s: 2.0}\n"
        f"  fault_injector: {{topics: [/tank2/level], faults: {faults}}}\n")
    out = tmp_path / "out"
    rclpy.init()
    node = rclpy.create_node("wncs_probe_services")
    seen = {"events": [], "fwd": [], "raw": []}
    node.create_subscription(FaultInjection, "/fault_injection/events", seen["events"].append, LATCHED)
    subs = [node.create_subscription(Measurement, "/tank2/level", seen["fwd"].append, DEEP),
            node.create_subscription(Measurement, "/tank2/level_raw", seen["raw"].append, DEEP)]
    clients = {name: node.create_client(ty, f"/fault_injector/{name}")
               for name, ty in (("list_faults", ListFaults), ("set_fault", SetFault),
                                ("clear_fault", ClearFault))}
    # The first slot comes 40 s after the start: the probe must have matched both level
    # topics by then, or it misses the run (a CI run once saw none of /tank2/level_raw
    # after the former 10 s wait within a 20 s delay).
    suite = launch(launch_file, out, 40)
    try:
        start = time.monotonic()
        for name, client in clients.items():
            assert client.wait_for_service(timeout_sec=20), f"/fault_injector/{name} not served"
        while time.monotonic() < start + 30 and not all(s.get_publisher_count() for s in subs):
            rclpy.spin_once(node, timeout_sec=0.05)
        unmatched = [s.topic_name for s in subs if not s.get_publisher_count()]
        assert not unmatched, f"no publisher of {unmatched} 30 s after the start"

        def listed():
            r = call(node, clients["list_faults"], ListFaults.Request())
            assert len(r.faults) == len(r.active)
            return {f.name: (f, a) for f, a in zip(r.faults, r.active)}

        def set_fault(**fields):
            fault = FaultInjection(topic="/tank2/level", channel="tank2.sensor", kind="bias",
                                   magnitude=0.05, start_slot=6000, end_slot=10800)
            for k, v in fields.items():
                setattr(fault, k, v)
            return call(node, clients["set_fault"], SetFault.Request(fault=fault))

        before = listed()
        assert set(before) == {"file_b"}, before
        fault, active = before["file_b"]
        assert (fault.kind, fault.magnitude, fault.start_slot, fault.end_slot, active) == \
            ("bias", 0.03, 2400, 4800, False)
        # Rejected, with the field named; nothing changes.
        for bad, field in (({"name": "bad", "kind": "wobble"}, "kind"),
                           ({"name": "bad", "start_slot": 9000, "end_slot": 8000}, "end_slot"),
                           ({"name": "bad", "topic": "/tank1/level"}, "topic"), ({}, "name")):
            r = set_fault(**bad)
            assert not r.accepted and r.message.startswith(field + ":"), (bad, r.message)
        assert set(listed()) == {"file_b"}
        # Accepted: listed until cleared.
        r = set_fault(name="svc_b")
        assert r.accepted and "svc_b" in r.message, r.message
        assert set_fault(name="svc_tmp", start_slot=100, end_slot=200).accepted
        assert set(listed()) == {"file_b", "svc_b", "svc_tmp"}
        assert listed()["svc_b"][0].end_slot == 10800
        r = call(node, clients["clear_fault"], ClearFault.Request(name="svc_tmp"))
        assert r.cleared == 1, r.message
        r = call(node, clients["clear_fault"], ClearFault.Request(name="no_such_fault"))
        assert r.cleared == 0 and "no fault" in r.message, r.message
        assert set(listed()) == {"file_b", "svc_b"}
        spin_while(node, suite, 240)
        code, log = finish(suite, 10)
    finally:
        if suite.poll() is None:
            suite.kill()
        node.destroy_node()
        rclpy.shutdown()
    assert code == 0, log
    act = {e.name: e.slot for e in seen["events"] if e.action == FaultInjection.ACTIVATED}
    deact = {e.name: e.slot for e in seen["events"] if e.action == FaultInjection.DEACTIVATED}
    assert set(act) == {"file_b", "svc_b"}, act  # the cleared one never acted
    assert 6000 <= act["svc_b"] < 6000 + 24 and 10800 <= deact["svc_b"] < 10800 + 24, (act, deact)
    assert 2400 <= act["file_b"] < 2400 + 24
    # The set fault acted on the proxied topic, exactly in its window.
    raw = {m.slot: m for m in seen["raw"]}
    fwd = {m.slot: m for m in seen["fwd"]}
    assert raw and set(raw) == set(fwd), "the probe missed messages of /tank2/level"
    for s in sorted(raw):
        add = 0.05 if 6000 <= s < 10800 else 0.03 if 2400 <= s < 4800 else 0.0
        assert fwd[s].values[0] == raw[s].values[0] + add, s
    summary = json.loads((out / "summary.json").read_text())
    scores = {s["name"]: s for s in summary["injections"]}
    assert set(scores) == {"file_b", "svc_b"}, scores
    assert scores["svc_b"]["activated_s"] == pytest.approx(act["svc_b"] * 1e-3)
    assert scores["svc_b"]["deactivated_s"] == pytest.approx(deact["svc_b"] * 1e-3)
