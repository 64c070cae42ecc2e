"""Test setup shared by the whole suite.

The ROS-free core is importable straight from the source tree, so core tests run with or
without a colcon build; ROS tests need the sourced workspace (see scripts/env.sh).
"""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for src in ("tog_sim", "tog_synergy", "tog_policy"):
    path = str(REPO / "ros2_ws" / "src" / src)
    if path not in sys.path:
        sys.path.insert(0, path)
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
