"""ros2 launch file for the suite of centralized.yaml, with the same files (see wncs_launch.py).

The centralized three-tank of Section 6.2 over DDS: tanks, pumps, coordinator, MCU
(PI + fault-augmented Krein estimator), supervisor and the TDMA clock.

Run: ros2 launch launch_scripts/centralized.launch.py [mode:=lockstep|realtime] [periods:=N] [out:=DIR]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wncs_launch import generate  # noqa: E402


def generate_launch_description():
    return generate("centralized.yaml")
