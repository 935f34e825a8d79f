"""ros2 launch file for the suite of decentralized.yaml, with the same files (see wncs_launch.py).

The decentralized three-tank of Section 6.3 over DDS: tanks, pumps, one control station
per tank (observer with shared residuals (5.11)), supervisor and the TDMA clock. One process
per node solves the scenario's LMI design in every station's process at start-up.

Run: ros2 launch launch_scripts/decentralized.launch.py [mode:=lockstep|realtime] [periods:=N] [out:=DIR]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wncs_launch import generate  # noqa: E402


def generate_launch_description():
    return generate("decentralized.yaml")
