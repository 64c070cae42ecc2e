"""scripts/grasp_start_stop.py tells a Ctrl-C that landed before any code of ours (retried) from one
that our code turned into a traceback (a defect): the classification the start/stop test relies on."""

import importlib.util
import sys

from rosutil import REPO

_spec = importlib.util.spec_from_file_location("grasp_start_stop", REPO / "scripts" / "grasp_start_stop.py")
start_stop = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = start_stop
_spec.loader.exec_module(start_stop)

WRAPPER = """Traceback (most recent call last):
  File "/x/ros2_ws/install/tog_policy/lib/tog_policy/grasp", line 33, in <module>
    sys.exit(load_entry_point('tog-policy', 'console_scripts', 'grasp')())
  File "<frozen importlib._bootstrap>", line 241, in _call_with_frames_removed
KeyboardInterrupt
"""
SITE = """Traceback (most recent call last):
  File "<frozen site>", line 626, in <module>
KeyboardInterrupt
"""
OURS = """Traceback (most recent call last):
  File "/x/ros2_ws/install/tog_policy/lib/tog_policy/grasp", line 33, in <module>
  File "/x/ros2_ws/build/tog_policy/tog_policy/nodes/grasp.py", line 58, in <module>
    import numpy as np
KeyboardInterrupt
"""


def test_a_ctrl_c_in_site_or_the_entry_point_wrapper_is_before_our_code():
    assert start_stop.interrupted_before_our_code(SITE)
    assert start_stop.interrupted_before_our_code(WRAPPER)


def test_a_traceback_through_our_source_is_not_excused():
    assert not start_stop.interrupted_before_our_code(OURS)
    assert not start_stop.interrupted_before_our_code("exit 130, no traceback")
