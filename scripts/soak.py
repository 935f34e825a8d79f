"""The realtime soak (issue 23; not in CI): the centralized suite in realtime for MINUTES
minutes, one process per node; each minute the resident memory (VmRSS) of every node process
and the supervisor's deadline misses so far (its /diagnostics `deadline_misses`, read by a real
rclpy subscriber), then each node's RSS growth (least-squares slope over the run, MB/min) and
the misses per minute. Run through scripts/soak, which sets up the ROS environment and a
private network namespace."""

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

ROOT = Path(__file__).resolve().parent.parent
NODE = ROOT / "target" / "release" / "wncs-node"
LAUNCH = ROOT / "launch_scripts" / "centralized.yaml"
T_PERIOD = 0.024


def rss_mb(pid):
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    m = re.search(r"^VmRSS:\s+(\d+) kB", text, re.M)
    return int(m.group(1)) / 1024 if m else None


def node_processes(launcher):
    """{node name: pid} of the launcher's children (`wncs-node node --node NAME ...`)."""
    out = subprocess.run(["pgrep", "-P", str(launcher)], capture_output=True, text=True).stdout.split()
    nodes = {}
    for pid in out:
        try:
            args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"--node" in args:
            nodes[args[args.index(b"--node") + 1].decode()] = int(pid)
    return nodes


def slope(points):
    """Least-squares slope of (x, y) points."""
    n = len(points)
    if n < 2:
        return 0.0
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    return sum((x - mx) * (y - my) for x, y in points) / sxx if sxx else 0.0


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=int, default=30)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "soak")
    ap.add_argument("--node", type=Path, default=NODE, help="the wncs-node binary (default: the release build)")
    args = ap.parse_args()
    periods = int(args.minutes * 60 / T_PERIOD) + 200
    log = open(args.out.parent / f"{args.out.name}.log", "w") if args.out.parent.exists() else subprocess.DEVNULL
    suite = subprocess.Popen([str(args.node), "launch", str(LAUNCH), "--mode", "realtime", "--periods", str(periods),
                              "--out", str(args.out)], stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node("wncs_soak")
    misses = {}

    def on_diagnostics(a):
        for s in a.status:
            for kv in s.values:
                if kv.key == "deadline_misses":
                    misses[s.hardware_id] = int(kv.value)

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin)
    spin.start()
    rows = []  # (minute, {node: MB}, misses)
    try:
        time.sleep(10)  # the nodes start and the run begins
        for minute in range(args.minutes + 1):
            if suite.poll() is not None:
                print(f"the suite ended early (exit {suite.returncode})", file=sys.stderr)
                break
            nodes = node_processes(suite.pid)
            rss = {name: rss_mb(pid) for name, pid in sorted(nodes.items())}
            rows.append((minute, rss, sum(misses.values())))
            cells = " ".join(f"{n} {v:.1f}" for n, v in rss.items() if v is not None)
            print(f"minute {minute:3d}: misses {rows[-1][2]:6d} | RSS MB: {cells}", flush=True)
            if minute < args.minutes:
                time.sleep(60)
    finally:
        suite.send_signal(2)
        try:
            suite.wait(timeout=60)
        except subprocess.TimeoutExpired:
            suite.kill()
        executor.shutdown()
        spin.join()
        node.destroy_node()
        rclpy.shutdown()
    if len(rows) < 2:
        return 1
    # The first minutes hold start-up (DDS discovery, allocator warm-up): the second half
    # says whether memory grows.
    print("\n| node | RSS first (MB) | RSS last (MB) | slope, whole run (MB/min) | slope, second half (MB/min) |")
    print("| --- | --- | --- | --- | --- |")
    for name in rows[0][1]:
        pts = [(m, r[name]) for m, r, _ in rows if r.get(name) is not None]
        half = pts[len(pts) // 2:]
        print(f"| {name} | {pts[0][1]:.1f} | {pts[-1][1]:.1f} | {slope(pts):+.3f} | {slope(half):+.3f} |")
    per_minute = [b[2] - a[2] for a, b in zip(rows, rows[1:])]
    print(f"\ndeadline misses per minute: {per_minute}")
    print(f"misses per minute, first half {sum(per_minute[:len(per_minute) // 2])}, "
          f"second half {sum(per_minute[len(per_minute) // 2:])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
