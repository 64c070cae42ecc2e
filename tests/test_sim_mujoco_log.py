"""MuJoCo's warnings go to Python logging (tog_sim.mujoco_log), and a nominal episode has none."""

from __future__ import annotations

import logging
import subprocess
import sys
import textwrap

from tog_sim import mujoco_log
from tog_sim.env import EnvConfig
from tog_sim.scripted import acceptance_check


def test_a_warning_is_logged_and_counted_and_no_log_file_is_written(tmp_path):
    """A fresh process that imports tog_sim.scene and blows a model up: the warning is on the
    tog_sim.mujoco logger, counted once, and no MUJOCO_LOG.TXT appears in its working directory."""
    script = textwrap.dedent(f"""
        import logging, sys
        sys.path[:0] = {sys.path!r}
        logging.basicConfig(format="%(name)s %(levelname)s %(message)s", stream=sys.stdout)
        import mujoco
        import tog_sim.scene
        from tog_sim import mujoco_log
        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
        data = mujoco.MjData(model)
        data.qvel[:] = 1e20
        mujoco.mj_step(model, data)
        print("count", mujoco_log.warning_count(), int(data.warning.number.sum()))
    """)
    run = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "tog_sim.mujoco WARNING MuJoCo: Nan, Inf or huge value in QVEL" in run.stdout, run.stdout
    assert "count 1 1" in run.stdout, run.stdout
    assert list(tmp_path.iterdir()) == [], "MuJoCo wrote a file instead of logging"


def test_a_nominal_scripted_episode_raises_no_mujoco_warning(caplog):
    """Every object at every intent point, scripted: a MuJoCo warning there is a model defect."""
    before = mujoco_log.warning_count()
    with caplog.at_level(logging.WARNING, logger=mujoco_log.LOGGER.name):
        results = acceptance_check(EnvConfig(), episode_s=5.0, hold_s=0.5)
    assert all(r["success"] for r in results), results  # the episode was the nominal one
    warnings = [r.getMessage() for r in caplog.records if r.name == mujoco_log.LOGGER.name]
    assert warnings == [] and mujoco_log.warning_count() == before, warnings
