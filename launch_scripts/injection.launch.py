"""ros2 launch file for the suite of injection.yaml, with the same files (see wncs_launch.py).

The centralized suite on the fault-free plant with the fault injector proxying the level
and pump command topics (faults from params/faults/thesis_sensor.yaml and live commands).

Run: ros2 launch launch_scripts/injection.launch.py [mode:=lockstep|realtime] [periods:=N] [out:=DIR]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wncs_launch import generate  # noqa: E402


def generate_launch_description():
    return generate("injection.yaml")
