"""ros2 launch file for the suite of example_1.yaml, with the same files (see wncs_launch.py).

Example 1 over DDS: a `subsystem` node per sub-system (s1, s2, s3), coordinator, MCU
(PI loops + fault-augmented Krein estimator), supervisor and the TDMA clock.

Run: ros2 launch launch_scripts/example_1.launch.py [mode:=lockstep|realtime] [periods:=N] [out:=DIR]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wncs_launch import generate  # noqa: E402


def generate_launch_description():
    return generate("example_1.yaml")
