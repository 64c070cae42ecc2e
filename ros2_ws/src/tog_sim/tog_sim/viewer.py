"""MuJoCo's passive viewer on a running simulation, without touching its physics.

``SimViewer(model, data, lock)`` opens ``mujoco.viewer.launch_passive`` on a *mirror* of the
simulation: a copy of the model and an ``MjData`` of its own. A thread of its own, ``rate_hz``
times a second, copies the simulation's state into the mirror under the caller's lock
(``mj_copyData``, a few microseconds), runs ``mj_forward`` on the mirror outside it and hands
it to the viewer. So the viewer never slows stepping by more than that copy, and nothing done
in the window (mouse perturbations, the reset key, UI physics options) can reach the
simulation: its trajectories are those without a viewer.

The viewer's render loop draws one frame per refresh (it is held on its own lock between
refreshes); with software OpenGL (Xvfb, llvmpipe) a frame costs tens of milliseconds of CPU,
so keep ``rate_hz`` low there.

``display_problem()`` says in one line why no window can open (no ``DISPLAY``, GLFW cannot
initialise), or None.
"""

from __future__ import annotations

import copy
import os
import queue
import threading
import warnings

import mujoco

OPEN_TIMEOUT_S = 20.0
"""How long to wait for the viewer's window before giving up (``launch_passive`` itself never times out)."""


def display_problem() -> str | None:
    """None where the viewer can open a window; else one line saying why not and what to do."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY is not set): run on a desktop, or under Xvfb (xvfb-run -a ...)"
    try:
        import glfw
    except ImportError as exc:
        return f"the glfw package is missing ({exc}): pip install glfw"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # glfw warns on failure; the line below says it once
        if not glfw.init():
            return f"GLFW cannot open the display {os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')}"
    return None


class SimViewer:
    """The passive viewer on a mirror of ``data`` (see the module docstring); ``close()`` ends it."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, lock, rate_hz: float = 30.0):
        if not rate_hz > 0:
            raise ValueError(f"viewer rate must be > 0 Hz, got {rate_hz}")
        problem = display_problem()
        if problem is not None:
            raise RuntimeError(problem)
        import mujoco.viewer

        self._data, self._lock, self._period_s = data, lock, 1.0 / rate_hz
        self._model = copy.copy(model)  # the window's UI may change model options: never the sim's
        self._mirror = mujoco.MjData(self._model)
        with lock:
            mujoco.mj_copyData(self._mirror, model, data)
        before = set(threading.enumerate())
        self.handle = _launch(self._model, self._mirror)
        # mujoco.viewer's own render thread: joined on close, before the model and data it draws go away.
        self._render_threads = [t for t in set(threading.enumerate()) - before if t.name != "sim_viewer_launch"]
        self._set_camera()
        self.syncs = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim_viewer", daemon=True)
        self._thread.start()

    def _set_camera(self) -> None:
        """A free camera on the robot and the table (the user can move it)."""
        with self.handle.lock():
            cam = self.handle.cam
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = (0.45, 0.0, 0.3)
            cam.distance, cam.azimuth, cam.elevation = 2.2, 135.0, -25.0

    @property
    def running(self) -> bool:
        """Whether it still refreshes: False once the window was closed (by the user or ``close``)."""
        return self._thread.is_alive()

    def _run(self) -> None:
        while not self._stop.is_set() and self.handle.is_running():
            # The render loop waits on the viewer's lock while we hold it: one frame per period.
            with self.handle.lock():
                if self._stop.wait(self._period_s):
                    break
            if not self.handle.is_running():
                break
            with self._lock:
                mujoco.mj_copyData(self._mirror, self._model, self._data)
            mujoco.mj_forward(self._model, self._mirror)
            self.handle.sync()
            self.syncs += 1

    def close(self) -> None:
        """Stop refreshing, close the window and wait for the viewer's render thread to end."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.handle.close()
        for thread in self._render_threads:
            thread.join(5.0)


def _launch(model: mujoco.MjModel, data: mujoco.MjData):
    """``launch_passive`` with a deadline: if its render thread fails (no GLX, say), it would wait forever."""
    import mujoco.viewer

    result: queue.Queue = queue.Queue(1)

    def launch() -> None:
        try:
            result.put(mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False))
        except Exception as exc:  # noqa: BLE001 - reported to the caller below
            result.put(exc)

    threading.Thread(target=launch, name="sim_viewer_launch", daemon=True).start()
    try:
        out = result.get(timeout=OPEN_TIMEOUT_S)
    except queue.Empty:
        raise RuntimeError(f"the viewer window did not open within {OPEN_TIMEOUT_S:g} s") from None
    if isinstance(out, Exception):
        raise RuntimeError(f"the viewer failed to open: {out}") from out
    return out
