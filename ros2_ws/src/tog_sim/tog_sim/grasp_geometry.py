"""Geometry of a grasp from above, shared by the scripted grasp and the start-state curriculum.

Pure functions of object poses and part axes: no env, no policy, no MuJoCo.
"""

from __future__ import annotations

import numpy as np

INTENT_PART_AXIS_OBJ: dict[tuple[str, str], tuple[float, float, float]] = {
    ("hammer", "use"): (0.0, 1.0, 0.0),
    ("hammer", "handoff"): (1.0, 0.0, 0.0),
    ("flashlight", "use"): (0.0, 1.0, 0.0),
    ("flashlight", "handoff"): (0.0, 1.0, 0.0),
    ("light_bulb", "use"): (0.0, 1.0, 0.0),
    ("light_bulb", "handoff"): (0.0, 1.0, 0.0),
}
"""Long axis (object frame) of the part each (object, intent) grasps: the hammer's handle lies
along +y and its head along +x; the flashlight and the bulb lie along +y."""


PART_GRASP_OFFSET_M: dict[tuple[str, str], tuple[float, float]] = {
    ("hammer", "use"): (0.0, 0.0),
    ("hammer", "handoff"): (0.0, -0.02),
    ("flashlight", "use"): (0.0, -0.01),
    ("flashlight", "handoff"): (0.0, -0.01),
    ("light_bulb", "use"): (0.0, -0.02),
    ("light_bulb", "handoff"): (0.0, 0.0),
}
"""Where the intent's target sits relative to the grasp centre of the scripted grasp, in the palm
frame of ``palm_down_rotation`` (m): (along the fingers, x; across, along the part's axis, y). The
scripted grasp (``scripted.PART_GRASPS``) closes there and the start-state curriculum can start
above it (``start_curriculum.aim: part_grasp``); chosen by a sweep in this env (offsets along the
fingers -0.01..0.01 m, across -0.02..0.02 m)."""


def palm_down_rotation(object_rot: np.ndarray, part_axis_obj: np.ndarray) -> np.ndarray:
    """Palm-site orientations (N, 3, 3) for grasping a part from above: palm normal (+z) along
    world -z, the palm's y axis along the part's long axis (``part_axis_obj`` (N, 3), object
    frame) projected on the table, and the fingers (+x) pointing away from the robot.
    ``object_rot`` (N, 3, 3): object orientations."""
    axis = np.einsum("nij,nj->ni", object_rot, part_axis_obj)
    axis[:, 2] = 0.0
    axis /= np.linalg.norm(axis, axis=1, keepdims=True) + 1e-12
    axis = np.where(axis[:, 1:2] > 0, -axis, axis)  # fingers (y x z) then point away (+x)
    down = np.tile([0.0, 0.0, -1.0], (axis.shape[0], 1))
    fingers = np.cross(axis, down)
    return np.stack([fingers, axis, down], axis=2)
