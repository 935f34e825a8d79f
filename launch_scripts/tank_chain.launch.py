"""ros2 launch file for the suite of tank_chain.yaml, with the same files (see wncs_launch.py).

The six-tank chain over DDS: tanks 1..6, pumps on tanks 1 and 6, coordinator, MCU
(PI loops + fault-augmented Krein estimator), supervisor and the TDMA clock.

Run: ros2 launch launch_scripts/tank_chain.launch.py [mode:=lockstep|realtime] [periods:=N] [out:=DIR]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wncs_launch import generate  # noqa: E402


def generate_launch_description():
    return generate("tank_chain.yaml")
