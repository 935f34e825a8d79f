#!/usr/bin/env python3
"""The sensor -> coordinator -> estimator -> supervisor path as rclpy nodes, against the
same path of the wncs suite in realtime mode (issue 8's DDS latency target).

What a user would write instead of wncs's nodes: four rclpy processes on loopback,

    sensor       publishes wncs_msgs/Measurement on /tank1/level every PERIOD (a timer)
    coordinator  relays each one to /coordinator1/measurements
    estimator    turns each one into a wncs_msgs/FaultEstimate on /fe/py/estimate
    supervisor   takes the estimate and records its latency

with the QoS of the wncs suite in realtime mode (sensor topics BestEffort KeepLast(1),
estimates Reliable) and rmw_fastrtps_cpp. The latency is measured as wncs's supervisor
measures it (nodes/src/node/supervisor.rs): from the sensor sample's DDS source timestamp
(its send time) to the estimate's arrival at the supervisor's callback, both on this
host's clock. The relays compute nothing: rclpy's best case, while wncs's mcu runs the
estimator between the hops.

Usage (in the ROS environment of scripts/ros-env, inside a private network namespace, as
scripts/compare runs it):

    relay_rclpy.py --seconds 30 --period-ms 6 --wncs-dds "one process per node=DIR/dds.json" \
        --wncs-dds "composed=DIR2/dds.json" --wncs-dds "composed, intra-process=DIR3/dds.json"

prints the section of the table (ours from the `latency_us` of each wncs run's `dds.json`,
labelled, theirs measured here), the targets for each wncs run, and one line
`RESULT <json>`. A run labelled "..., intra-process" handed its messages between the nodes in
memory (`--intra-process`): it is printed and plotted as such, not as a DDS path. With
`--realtime-priority N` the relays run under SCHED_FIFO at N with locked memory, as
`wncs launch --realtime-priority N` runs wncs's nodes: compare such runs with each other.
Exit status: 0 measured, 2 a run failed.
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import time

# Issue 8's targets for the realtime path.
TARGET_P99_US = 1000.0
TARGET_RATIO = 2.0

ROLES = ("supervisor", "estimator", "coordinator", "sensor")
SENSOR_TOPIC = "/tank1/level"
RELAY_TOPIC = "/coordinator1/measurements"
ESTIMATE_TOPIC = "/fe/py/estimate"


def qos():
    """(sensor QoS, estimate QoS) as wncs's nodes/src/qos.rs gives them in realtime mode."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    sensor = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    estimate = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    return sensor, estimate


def realtime(priority):
    """This process under SCHED_FIFO at `priority`, its memory locked: what
    `wncs launch --realtime-priority` gives every node process (nodes/src/priority.rs)."""
    import ctypes

    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
        raise OSError(ctypes.get_errno(), "mlockall")


def run_role(role, args):
    """One node of the rclpy path, spinning until SIGTERM; the supervisor writes its
    latencies (us, one per line) to args.latencies when it stops."""
    if args.realtime_priority:
        realtime(args.realtime_priority)
    import rclpy
    from rclpy.node import Node
    from wncs_msgs.msg import FaultEstimate, Measurement

    rclpy.init()
    node = Node(f"py_{role}")
    sensor_qos, estimate_qos = qos()
    latencies = []

    if role == "sensor":
        pub = node.create_publisher(Measurement, SENSOR_TOPIC, sensor_qos)
        count = [0]

        def tick():
            m = Measurement(slot=count[0], subsystem=0, values=[0.3], valid=[True])
            m.header.stamp = node.get_clock().now().to_msg()
            m.header.frame_id = "tank1"
            pub.publish(m)
            count[0] += 1

        node.create_timer(args.period_ms / 1e3, tick)
    elif role == "coordinator":
        pub = node.create_publisher(Measurement, RELAY_TOPIC, sensor_qos)
        # The relay keeps the sample's send time for the supervisor: the header stamp of the
        # sensor's message is overwritten with its DDS source timestamp.
        def relay(m, info):
            ns = info["source_timestamp"]
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            pub.publish(m)

        node.create_subscription(Measurement, SENSOR_TOPIC, relay, sensor_qos)
    elif role == "estimator":
        pub = node.create_publisher(FaultEstimate, ESTIMATE_TOPIC, estimate_qos)

        def estimate(m):
            e = FaultEstimate(slot=m.slot, source="py", estimator="relay", channels=["tank1.sensor"],
                              estimate=[0.0], fresh=[True], gamma=0.0, conditions_ok=True)
            e.header = m.header
            pub.publish(e)

        node.create_subscription(Measurement, RELAY_TOPIC, estimate, sensor_qos)
    else:
        def arrive(e):
            now = time.time_ns()
            sent = e.header.stamp.sec * 1_000_000_000 + e.header.stamp.nanosec
            latencies.append((now - sent) / 1e3)

        node.create_subscription(FaultEstimate, ESTIMATE_TOPIC, arrive, estimate_qos)

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    if role == "supervisor":
        with open(args.latencies, "w") as f:
            f.writelines(f"{x}\n" for x in latencies)
    node.destroy_node()
    rclpy.shutdown()


def quantiles(xs):
    """p50, p99, max of `xs` as wncs's supervisor computes them (nearest rank)."""
    xs = sorted(xs)
    q = lambda p: xs[round((len(xs) - 1) * p)]  # noqa: E731
    return q(0.5), q(0.99), xs[-1]


def measure(args):
    """Runs the four rclpy processes for args.seconds; the supervisor's latencies (us)."""
    latencies = os.path.join(args.workdir, "rclpy_latencies.txt")
    procs = []
    for role in ROLES:
        cmd = [sys.executable, __file__, "--role", role, "--period-ms", str(args.period_ms), "--latencies", latencies]
        if args.realtime_priority:
            cmd += ["--realtime-priority", str(args.realtime_priority)]
        procs.append((role, subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)))
        if role == "supervisor":
            time.sleep(1.0)  # the consumers first, as wncs's launcher waits for every node
    # A role that cannot start (SCHED_FIFO refused, rclpy missing) is reported at once.
    time.sleep(min(3.0, args.seconds))
    early = [f"{role} exited {p.returncode}: {p.stderr.read()[-800:]}" for role, p in procs if p.poll() is not None]
    if early:
        for _, p in procs:
            p.kill()
        raise RuntimeError("; ".join(early))
    time.sleep(max(0.0, args.seconds - 3.0))
    failed = []
    for role, p in reversed(procs):
        if p.poll() is not None:
            failed.append(f"{role} exited {p.returncode}: {p.stderr.read()[-800:]}")
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            failed.append(f"{role} did not stop on SIGTERM")
    if failed:
        raise RuntimeError("; ".join(failed))
    with open(latencies) as f:
        xs = [float(line) for line in f]
    if len(xs) < 100:
        raise RuntimeError(f"the rclpy supervisor received {len(xs)} estimates in {args.seconds} s")
    return xs


def priority(v):
    """A SCHED_FIFO priority, 1..99 (argparse type)."""
    p = int(v)
    if not 1 <= p <= 99:
        raise argparse.ArgumentTypeError(f"{v} is not a SCHED_FIFO priority (1..99)")
    return p


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--role", choices=ROLES, help=argparse.SUPPRESS)
    p.add_argument("--latencies", help=argparse.SUPPRESS)
    p.add_argument("--seconds", type=float, default=30.0, help="length of the rclpy run")
    p.add_argument("--period-ms", type=float, default=6.0, help="the sensor's sampling period")
    p.add_argument("--wncs-dds", action="append", default=[], metavar="[LABEL=]FILE",
                   help="dds.json of a wncs realtime run to compare with (repeatable)")
    p.add_argument("--workdir", default=".", help="directory for the latency file")
    p.add_argument("--realtime-priority", type=priority, metavar="1..99",
                   help="run the relays under SCHED_FIFO at this priority, memory locked, as the wncs "
                        "runs compared with (wncs launch --realtime-priority)")
    args = p.parse_args()
    if args.role:
        return run_role(args.role, args)

    runs = []
    for spec in args.wncs_dds:
        label, sep, path = spec.partition("=")
        if not sep:
            label, path = "", spec
        try:
            with open(path) as f:
                dds = json.load(f)
            ours = dds["latency_us"]
            if not ours:
                raise KeyError("latency_us is empty")
            # A latency compares only with one of the same scheduling.
            if dds.get("realtime_priority") != args.realtime_priority:
                print(f"relay_rclpy: {path}: realtime_priority {dds.get('realtime_priority')}, but these relays run "
                      f"under {args.realtime_priority} (--realtime-priority)", file=sys.stderr)
                return 2
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"relay_rclpy: {path}: no latency_us ({e})", file=sys.stderr)
            return 2
        runs.append((label or "wncs", ours, dds.get("latency_samples", "-")))
    if not runs:
        print("relay_rclpy: no --wncs-dds run to compare with", file=sys.stderr)
        return 2
    try:
        xs = measure(args)
    except RuntimeError as e:
        print(f"relay_rclpy: {e}", file=sys.stderr)
        return 2
    theirs = quantiles(xs)
    verdict = lambda ok: "pass" if ok else "miss"  # noqa: E731
    print("| sensor -> estimate -> supervisor, realtime, loopback | p50 | p99 | max | samples |")
    print("| --- | --- | --- | --- | --- |")
    for label, ours, samples in runs:
        print(f"| wncs, {label} (tank -> coordinator -> mcu -> supervisor) | {ours[0]:.0f} us | {ours[1]:.0f} us "
              f"| {ours[2]:.0f} us | {samples} |")
    fifo = f", SCHED_FIFO {args.realtime_priority}" if args.realtime_priority else ""
    print(f"| rclpy relays, one process per node{fifo} (sensor -> coordinator -> estimator -> supervisor) "
          f"| {theirs[0]:.0f} us | {theirs[1]:.0f} us | {theirs[2]:.0f} us | {len(xs)} |")
    print()
    result = {"rclpy_us": list(theirs), "rclpy_samples": len(xs), "wncs": []}
    figures = []
    for label, ours, _ in runs:
        ratio = theirs[1] / ours[1]
        print(f"wncs, {label}: p99 ratio rclpy / wncs {ratio:.2f} (target >= {TARGET_RATIO:g}: "
              f"{verdict(ratio >= TARGET_RATIO)}); p99 {ours[1]:.0f} us (target < {TARGET_P99_US:.0f} us: "
              f"{verdict(ours[1] < TARGET_P99_US)})")
        result["wncs"].append({"label": label, "wncs_us": ours, "p99_ratio": ratio})
        # The plot's bar label, short enough not to run into the next one; an intra-process
        # run's path did not cross DDS between the nodes; a run under SCHED_FIFO is marked.
        base, marked, _ = label.partition(", SCHED_FIFO")
        short = {"one process per node": "DDS p99, processes", "composed": "DDS p99, composed",
                 "composed, intra-process": "p99, intra-process"}.get(base, f"p99, {base}") + (", FIFO" if marked else "")
        figures.append({"comparison": short, "wncs_s": ours[1] * 1e-6,
                        "theirs_s": theirs[1] * 1e-6, "theirs": "rclpy"})
    print("RESULT " + json.dumps(result))
    # The relays under SCHED_FIFO are a second run of this script: their figures go beside.
    name = "figures_relay_fifo.json" if args.realtime_priority else "figures_relay.json"
    with open(os.path.join(args.workdir, name), "w") as f:
        json.dump(figures, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
