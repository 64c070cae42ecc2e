"""``-p viewer:=true`` / ``bringup --viewer``: MuJoCo's passive viewer on the sim node, under Xvfb.

Xvfb is Debian's ``xvfb`` (``make setup`` installs it where apt can, as root); the screenshots
are X's own pixels (PIL's ImageGrab over XCB). The viewer must show the robot (not blank, and
the picture changes when the arm moves, and only then) and must not change the physics: the
graph's per-step joint states with the viewer on equal the trainer's env's.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from rosutil import Process, fresh_domain_id, ros_available, ros_env, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

INSTALL_XVFB = "apt-get install xvfb (make setup does this where it runs as root with apt)"
SCREENSHOT_ENV = "TOG_VIEWER_SCREENSHOT"
"""Set to a path to keep the test's screenshot of the grasp (the README's docs/viewer.png)."""


class Xvfb:
    """A virtual X display of its own (``-displayfd`` picks a free display number)."""

    def __init__(self, width: int = 1024, height: int = 768):
        binary = shutil.which("Xvfb")
        if binary is None:
            pytest.fail(f"Xvfb is not installed, so the viewer cannot be tested: {INSTALL_XVFB}")
        read, write = os.pipe()
        self.proc = subprocess.Popen([binary, "-displayfd", str(write), "-screen", "0", f"{width}x{height}x24",
                                      "-nolisten", "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE)
        os.close(write)
        number = b""
        try:
            while not number.endswith(b"\n"):
                chunk = os.read(read, 16)
                if not chunk:
                    raise AssertionError(f"Xvfb did not start: {self.proc.stderr.read().decode()}")
                number += chunk
        except BaseException:
            self.close()
            raise
        finally:
            os.close(read)
        self.display = f":{number.decode().strip()}"

    def __enter__(self) -> Xvfb:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def screenshot(self) -> np.ndarray:
        from PIL import ImageGrab, features

        assert features.check("xcb"), "this Pillow has no XCB support: ImageGrab cannot read the X display"
        return np.asarray(ImageGrab.grab(xdisplay=self.display).convert("RGB"))

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def changed_share(a: np.ndarray, b: np.ndarray) -> float:
    """Share of pixels that differ by more than a little in any channel."""
    return float(np.mean(np.max(np.abs(a.astype(int) - b.astype(int)), axis=2) > 24))


def _drawn_window(image: np.ndarray) -> bool:
    """A window of a viewer's size on the screen, with a scene drawn in it."""
    if not (image.max(axis=2) > 0).any():
        return False
    window = window_crop(image)
    return window.shape[0] > 200 and window.shape[1] > 200 and window.std() > 20


def window_crop(image: np.ndarray) -> np.ndarray:
    """The screenshot cut to the window (the rest of the Xvfb screen is black)."""
    rows, cols = np.nonzero(image.max(axis=2) > 0)
    return image[rows.min():rows.max() + 1, cols.min():cols.max() + 1]


@pytest.fixture(scope="module")
def xvfb():
    with Xvfb() as display:
        yield display


def test_the_viewer_shows_the_robot_and_leaves_the_physics_alone(xvfb, monkeypatch):
    """bringup --viewer: screenshots at the episode start (twice) and after two scripted grasps;
    the graph's joint states in those episodes equal the trainer's env's (viewer or not)."""
    from graphutil import Probe, start_episode
    from sensor_msgs.msg import JointState
    from test_graph import EPISODE_STEPS, env_joint_states, episode_joint_states, summary
    from tog_msgs.msg import EpisodeStatus

    domain = fresh_domain_id()
    env = ros_env(domain, DISPLAY=xvfb.display)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with Process(["ros2", "run", "tog_bringup", "bringup", "--viewer", "-p", "sim:viewer_hz:=10.0"], env=env) as bringup:
        probe = Probe()
        try:
            probe.subscribe(JointState, "/joint_states")
            probe.subscribe(EpisodeStatus, "/episode_status")
            bringup.wait_for_line("viewer open", timeout_s=60)
            start_episode(probe, "hammer", 0, seed=3)
            # The window maps and draws in its own time (CI, beside training: a 19 x 149 crop 1.5 s
            # after "viewer open"): wait for a drawn window, then for a few refreshes.
            wait_until(lambda: _drawn_window(xvfb.screenshot()), 30.0, lambda: time.sleep(0.2), "a drawn viewer window")
            shots = [xvfb.screenshot()]

            def settled() -> bool:  # a picture that the refreshes of the last second left as it was
                shots[:] = [*shots[-3:], xvfb.screenshot()]
                return len(shots) == 4 and all(changed_share(shot, shots[-1]) < 0.0005 for shot in shots[:-1])

            wait_until(settled, 30.0, lambda: time.sleep(0.3), "the viewer's picture to settle")
            start = shots[-1]
            time.sleep(0.5)  # not a wait: five refreshes at 10 Hz between the two pictures of the still sim
            start_again = xvfb.screenshot()
            result = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                                     "--scripted", "--episodes", "2", "--seed", "100"], capture_output=True, text=True,
                                    timeout=400, env=env)
            out = summary(result)
            assert out["episodes"] == 2, result.stderr
            def moved_on_screen() -> bool:  # a refresh after the episodes shows the moved arm
                shots[:] = [xvfb.screenshot()]
                return changed_share(start, shots[0]) > 0.01

            wait_until(moved_on_screen, 30.0, lambda: time.sleep(0.3), "the picture of the moved arm")
            lifted = shots[0]
            worst = 0.0
            for ep in out["results"]:
                graph_states = episode_joint_states(probe, ep["episode_id"])
                env_states, env_success = env_joint_states("hammer", "use", ep["seed"])
                assert sorted(graph_states) == list(range(EPISODE_STEPS + 1)), "lost or extra steps"
                worst = max(worst, max(float(np.max(np.abs(graph_states[k] - q))) for k, q in env_states.items()))
                assert ep["success"] == env_success
            assert worst <= 1e-9, f"with the viewer on, graph vs env deviates by {worst:.3e} rad"
        finally:
            probe.close()
        code = bringup.stop(timeout_s=15)
    assert code == 0 and "Traceback" not in bringup.output, bringup.output
    window = window_crop(start)
    assert window.shape[0] > 200 and window.shape[1] > 200, f"no viewer window on the screen: {window.shape}"
    assert window.std() > 20 and len(np.unique(window.reshape(-1, 3), axis=0)) > 500, "the window is blank"
    assert changed_share(start, start_again) < 0.001, "the picture changes while the sim stands still"
    moved = changed_share(start, lifted)
    assert moved > 0.01, f"the picture hardly changed when the arm moved ({100 * moved:.2f}% of pixels)"
    if os.environ.get(SCREENSHOT_ENV):
        from PIL import Image

        Path(os.environ[SCREENSHOT_ENV]).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(window_crop(lifted)).quantize(colors=128).save(os.environ[SCREENSHOT_ENV], optimize=True)


def test_without_a_display_the_sim_says_so_and_runs_on():
    env = ros_env(fresh_domain_id())
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    sim = Process(["ros2", "run", "tog_sim", "sim", "--ros-args", "-p", "viewer:=true"], env=env)
    with sim:
        line = sim.wait_for_line("viewer off", timeout_s=60)
        sim.wait_for_line("lockstep at 25 Hz", timeout_s=30)
        time.sleep(1.0)  # not a wait: the sim must still be running a second after it turned the viewer off
        assert sim.proc.poll() is None, sim.output
    assert "no display (DISPLAY is not set)" in line and "Xvfb" in line
    assert sim.proc.returncode == 0 and "Traceback" not in sim.output, sim.output
    assert sum("viewer" in ln for ln in sim.lines) == 1, sim.output


def test_nothing_done_in_the_window_reaches_the_physics(xvfb):
    """The viewer's mirror (tests/viewer_mirror_probe.py, in a process of its own): perturbing the
    window's model and data leaves the trajectory bit-identical; closing it stops the refresh."""
    import sys

    env = dict(os.environ, DISPLAY=xvfb.display)
    result = subprocess.run([sys.executable, str(Path(__file__).with_name("viewer_mirror_probe.py"))],
                            capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 0 and "mirror ok" in result.stdout, result.stdout + result.stderr
