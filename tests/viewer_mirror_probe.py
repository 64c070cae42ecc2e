"""Run by tests/test_viewer.py in a process of its own (with DISPLAY set): the viewer works on a
mirror, so perturbing its model and data, as the window's mouse forces and physics options do,
leaves the simulation bit-identical to one without a viewer; closing the window stops the
refresh. Prints "mirror ok" on success (a failed assert exits 1 with its message).

A process of its own because GLFW keeps its X connection until exit: an X server that goes
away first makes Xlib end the process with an I/O error.
"""

from __future__ import annotations

import threading
import time

import mujoco
import numpy as np

from tog_sim.scene import build_model
from tog_sim.viewer import SimViewer


def wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        time.sleep(0.01)


def main() -> None:
    model = build_model()
    reference, data = mujoco.MjData(model), mujoco.MjData(model)
    for d in (reference, data):
        d.ctrl[:] = 0.3 * model.actuator_ctrlrange[:, 1]
    for _ in range(100):
        mujoco.mj_step(model, reference)
    lock = threading.Lock()
    viewer = SimViewer(model, data, lock, rate_hz=50.0)
    try:
        shown_model, shown = viewer.handle.m, viewer.handle.d
        assert shown.qpos.ctypes.data != data.qpos.ctypes.data, "the viewer holds the sim's own MjData"
        assert shown_model.opt.gravity.ctypes.data != model.opt.gravity.ctypes.data, "the viewer holds the sim's MjModel"
        shown_model.opt.gravity[:] = (0.0, 0.0, 30.0)
        for step in range(100):
            with lock:
                shown.xfrc_applied[:] = 50.0
                mujoco.mj_step(model, data)
            if step % 10 == 0:
                time.sleep(0.03)  # not a wait: the stepping is paced so the viewer refreshes between steps
        assert viewer.syncs >= 2, f"the viewer refreshed {viewer.syncs} times while the sim stepped"
        after = viewer.syncs
        wait_for(lambda: viewer.syncs >= after + 2, 20.0, "viewer refreshes")
        assert np.array_equal(data.qpos, reference.qpos) and np.array_equal(data.qvel, reference.qvel), \
            "the viewer changed the trajectory"
        assert np.array_equal(shown.qpos, data.qpos), "the viewer does not show the sim's state"
        viewer.handle.close()  # as the window's close button does
        wait_for(lambda: not viewer.running, 10.0, "the refresh to stop once the window closed")
    finally:
        viewer.close()
    print("mirror ok", flush=True)


if __name__ == "__main__":
    main()
