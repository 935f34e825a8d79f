#!/usr/bin/env python3
"""Inject a sensor bias into a running wncs suite from rclpy and print the supervisor's alarm.

Usage (with the ROS environment of scripts/ros-env, next to a suite whose fault injector proxies
the topic, e.g. `wncs launch launch_scripts/injection.yaml` or nodes/tests/data/live_launch.yaml):

    python tests/python/inject_bias.py --topic /tank2/level --channel tank2.sensor \\
        --bias 0.05 --start-slot 20000 --slots 120000

It publishes a FaultInjection SET on /fault_injection/command whenever the injector's list
(/fault_injector/list_faults) lacks it (at first, and again should the launcher start the suite
again), prints the injector's ACTIVATED/DEACTIVATED events from /fault_injection/events (the ground
truth) and the FaultAlarm transitions of /supervisor/alarm, and exits after the first RAISED
alarm on the channel (or after --timeout seconds, with exit code 1).
"""

import argparse
import os
import sys
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from wncs_msgs.msg import FaultAlarm, FaultInjection  # noqa: E402
from wncs_msgs.srv import ListFaults  # noqa: E402

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
COMMAND = "/fault_injection/command"


def same(f, cmd):
    """Whether the listed fault `f` is the one `cmd` sets."""
    return (f.name, f.topic, f.channel, f.kind, f.magnitude, f.start_slot, f.end_slot) == \
        (cmd.name, cmd.topic, cmd.channel, cmd.kind, cmd.magnitude, cmd.start_slot, cmd.end_slot)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--topic", default="/tank2/level")
    p.add_argument("--channel", default="tank2.sensor")
    p.add_argument("--bias", type=float, default=0.05, help="m")
    p.add_argument("--start-slot", type=int, default=20000)
    p.add_argument("--slots", type=int, default=120000, help="window length in slots (1 ms)")
    p.add_argument("--name", default="rclpy_bias")
    p.add_argument("--timeout", type=float, default=300.0, help="s of wall time")
    a = p.parse_args()

    rclpy.init()
    node = rclpy.create_node("inject_bias")
    out = {"alarm": None}

    def on_event(e):
        what = {FaultInjection.ACTIVATED: "ACTIVATED", FaultInjection.DEACTIVATED: "DEACTIVATED"}
        print(f"event {what.get(e.action, e.action)} {e.name} on {e.topic} at slot {e.slot}", flush=True)

    def on_alarm(m):
        state = "RAISED" if m.state == FaultAlarm.RAISED else "CLEARED"
        print(f"alarm {state} {m.channel} at slot {m.slot} (t = {m.slot * 1e-3:.3f} s), "
              f"estimate {m.estimate:.4f} m, threshold {m.threshold} m", flush=True)
        if m.state == FaultAlarm.RAISED and m.channel == a.channel:
            out["alarm"] = m

    node.create_subscription(FaultInjection, "/fault_injection/events", on_event, LATCHED)
    node.create_subscription(FaultAlarm, "/supervisor/alarm", on_alarm, LATCHED)
    pub = node.create_publisher(FaultInjection, COMMAND, RELIABLE)
    lister = node.create_client(ListFaults, "/fault_injector/list_faults")
    cmd = FaultInjection(action=FaultInjection.SET, name=a.name, topic=a.topic, channel=a.channel,
                         kind="bias", magnitude=a.bias, start_slot=a.start_slot,
                         end_slot=a.start_slot + a.slots)
    cmd.header.frame_id = "inject_bias"
    # Once a second the injector's list says whether it has the fault; it has not at first,
    # nor after the launcher started the suite again because a node never became ready (the
    # command is volatile: a new injector has not seen it). A SET only when it is missing, so
    # an injection already acting is never replaced.
    deadline = time.monotonic() + a.timeout
    sent, asked, next_ask = False, None, 0.0
    while out["alarm"] is None and time.monotonic() < deadline:
        if asked is not None and not asked.done() and time.monotonic() > next_ask + 1.0:
            lister.remove_pending_request(asked)  # no answer in 2 s (an injector that died)
            asked = None
        if asked is not None and asked.done():
            listed = any(same(f, cmd) for f in asked.result().faults)
            if not listed and pub.get_subscription_count() > 0:
                pub.publish(cmd)
                sent = True
                next_ask = time.monotonic() + 1.0  # the SET's time to arrive before asking again
                print(f"SET {a.name}: bias {a.bias} m on {a.topic} for slots {a.start_slot}..{cmd.end_slot}",
                      flush=True)
            asked = None
        if asked is None and time.monotonic() >= next_ask and lister.service_is_ready():
            asked, next_ask = lister.call_async(ListFaults.Request()), time.monotonic() + 1.0
        rclpy.spin_once(node, timeout_sec=0.05)
    if not sent:
        print(f"no fault injector answered on /fault_injector/list_faults and listens on {COMMAND}",
              file=sys.stderr)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if out["alarm"] is not None else 1


if __name__ == "__main__":
    sys.exit(main())
