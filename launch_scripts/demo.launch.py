"""ros2 launch file for the suite of demo.yaml, with the same files (see wncs_launch.py).

The README's main job (`wncs demo`): the centralized suite on the demo scenario (the
(6.1) sensor faults on a compressed time axis, thesis-like noise, 120 s of plant time).

Run: ros2 launch launch_scripts/demo.launch.py [mode:=lockstep|realtime] [periods:=N] [out:=DIR]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wncs_launch import generate  # noqa: E402


def generate_launch_description():
    return generate("demo.yaml")
