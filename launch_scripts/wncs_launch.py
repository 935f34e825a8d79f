"""The shared part of the ``ros2 launch`` files in this directory.

Each ``*.launch.py`` starts the suite of the built-in launcher's file of the same name
(``centralized.launch.py`` -> ``centralized.yaml``): the same scenario, schedule and
parameter files, one process per node. The node list and each node's command line come from
``wncs-node launch FILE --list-nodes`` (:func:`node_commands`), so ``ros2 launch`` and
``wncs launch`` start exactly the same processes; nothing about the suite is repeated here.

Launch arguments (``ros2 launch launch_scripts/centralized.launch.py mode:=realtime``):
``mode`` (lockstep | realtime), ``periods``, ``out`` (the supervisor's output directory),
``start_delay`` (seconds), ``realtime_priority`` (SCHED_FIFO 1-99 for every node process,
memory locked; needs root or an rtprio limit). The executable is ``$WNCS_NODE`` or ``wncs-node`` on ``PATH``
(``cargo build --release -p wncs_nodes`` builds ``target/release/wncs-node``).

A node that exits with an error shuts the launch down, as the built-in launcher does.
Composition (``composed: true`` in the YAML) and intra-process delivery
(``intra_process: true``) are the built-in launcher's own and are not used here.
"""

import json
import os
import shutil
import subprocess

HERE = os.path.dirname(os.path.abspath(__file__))

#: Launch arguments and the ``wncs-node launch`` option each one sets.
ARGUMENTS = {
    "mode": ("--mode", "clock mode: lockstep | realtime (default: the launch file's)"),
    "periods": ("--periods", "periods to run (default: the launch file's or the scenario's)"),
    "out": ("--out", "directory for the supervisor's summary.json, trace.csv and plots"),
    "start_delay": ("--start-delay", "seconds the clock waits, once every node is ready"),
    "realtime_priority": ("--realtime-priority", "SCHED_FIFO priority (1-99) of every node process, memory locked"),
}


def wncs_node():
    """The ``wncs-node`` executable: ``$WNCS_NODE`` or the one on ``PATH``."""
    exe = os.environ.get("WNCS_NODE") or shutil.which("wncs-node")
    if not exe:
        raise RuntimeError(
            "wncs-node not found: put it on PATH or set WNCS_NODE "
            "(cargo build --release -p wncs_nodes gives target/release/wncs-node)"
        )
    return exe


def node_commands(launch_file, options=None, exe=None):
    """``[(name, argv)]``: every node of ``launch_file`` (a path, or a name in this
    directory) and the full command line that runs it, in start order.

    ``options`` maps :data:`ARGUMENTS` names to values (``None`` or ``""``: the file's).
    Raises ``subprocess.CalledProcessError`` with wncs-node's message (it names the file and
    field) if the launch file or its scenario is invalid.
    """
    exe = exe or wncs_node()
    path = launch_file if os.path.isabs(launch_file) else os.path.join(HERE, launch_file)
    if not os.path.exists(path):
        path = os.path.abspath(launch_file)
    cmd = [exe, "launch", path, "--list-nodes"]
    for name, value in (options or {}).items():
        if value not in (None, ""):
            cmd += [ARGUMENTS[name][0], str(value)]
    listed = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    return [(n["name"], [exe] + n["args"]) for n in listed["nodes"]]


def generate(launch_file):
    """The ``LaunchDescription`` of ``launch_file``'s suite (needs ROS 2's ``launch``)."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, EmitEvent, ExecuteProcess, OpaqueFunction
    from launch.actions import RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration

    def on_exit(event, _context):
        if event.returncode != 0:
            reason = f"node {event.action.name} died (exit {event.returncode})"
            return [EmitEvent(event=Shutdown(reason=reason))]
        return None

    def spawn(context):
        options = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        actions = []
        for name, argv in node_commands(launch_file, options):
            proc = ExecuteProcess(cmd=argv, name=name, output="screen", sigterm_timeout="5")
            actions += [proc, RegisterEventHandler(OnProcessExit(target_action=proc, on_exit=on_exit))]
        return actions

    declared = [DeclareLaunchArgument(n, default_value="", description=d) for n, (_, d) in ARGUMENTS.items()]
    return LaunchDescription(declared + [OpaqueFunction(function=spawn)])
