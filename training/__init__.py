"""tog training: recurrent PPO trainer, evaluation harness, benchmarks' helpers (ROS-free).

Run from the repository root (``python -m training.train``); the ROS-free packages under
``ros2_ws/src`` are put on ``sys.path`` here when they are not installed, so no colcon build
or sourced workspace is needed.
"""

import sys
from pathlib import Path

_SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
for _pkg in ("tog_sim", "tog_synergy", "tog_policy"):
    _path = str(_SRC / _pkg)
    if (_SRC / _pkg).is_dir() and _path not in sys.path:
        sys.path.append(_path)
