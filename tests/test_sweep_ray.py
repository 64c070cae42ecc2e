"""The sweep on a local Ray against the same grid in this process (TEST ENV arms, a few iterations):
the same reports; a worker killed mid-run and the sweep still completes, the run resumed; finished
runs not run again; a run of another config refused. Every Ray process is gone after each test.

A sweep on Ray is waited for while it progresses (``sweep_while_progressing``: files appear and grow
in its run and report folders, its task's worker uses CPU), not for a fixed time: on a loaded
machine Ray's processes and workers start slowly, and a fixed limit failed working sweeps."""

import gzip
import json
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import psutil
import pytest
import torch
import yaml

from tog_policy.checkpoint import load_checkpoint
from training import results_doc
from training.arm_run import EvalSettings, RunPaths, run_one
from training.arms import RunSpec, grid
from training.run_bundle import read_report
from training.sweep import RayOptions, run_in_process, run_on_ray

torch.set_num_threads(1)

ITERATIONS = 4
"""Iterations of a run: two checkpoints and validations (every 2), so best/ is chosen."""
TOY_ARM = {
    "env_kind": "toy",
    "env": {"episode_steps": 10},
    "num_envs": 12,
    "total_env_steps": 12 * 8 * ITERATIONS,
    "checkpoint_every": 2,
    "validation_every": 2,
    "validation_trials": 6,
    "validation_envs": 6,
    "log_every": 100,
    "ppo": {"horizon": 8, "num_minibatches": 2},
    "network": {"rnn_hidden": 8, "input_mlp": [8], "mlp": [8]},
}
REGISTRY = {"joint": (0, 1), "vae_d2": (0, 1)}
SETTINGS = EvalSettings(trials=12, seed=0, num_envs=6)
VOLATILE = {"run_wall_time_s", "eval_wall_time_s", "wall_time_s", "started"}
"""Report fields that time a run or date it: they differ between any two runs of the same thing."""
KILL_RUN_ITERATIONS = 12
"""Iterations of the run whose worker is killed after its first checkpoint (iteration 2): ten
iterations, four checkpoints and validations after it, a wide margin for the kill to land mid-run."""
STALL_S = 120.0
"""A sweep in which nothing progressed this long (s) is taken for hung. The longest quiet stretch of
a working one is Ray's start-up and a new worker's imports before its first metrics row: 12 s at
most on the 2-core machine beside a training and two busy processes (these tests, measured)."""


def _arms(root: Path, iterations: int = ITERATIONS) -> Path:
    """The two arms' configs under ``root``: joint trains ``iterations``, vae_d2 ``ITERATIONS``."""
    arms = root / "arms"
    arms.mkdir()
    (arms / "joint.yaml").write_text(yaml.safe_dump({**TOY_ARM, "total_env_steps": 12 * 8 * iterations}))
    (arms / "vae_d2.yaml").write_text(yaml.safe_dump({**TOY_ARM, "network": {**TOY_ARM["network"], "mlp": [4]}}))
    return arms


def comparable(value):
    """A report without the fields that time or date it."""
    if isinstance(value, dict):
        return {k: comparable(v) for k, v in value.items() if k not in VOLATILE}
    if isinstance(value, list):
        return [comparable(v) for v in value]
    return value


def _processes_titled(title: str) -> list[psutil.Process]:
    out = []
    for proc in psutil.Process().children(recursive=True):
        try:
            if proc.cmdline()[:1] == [title]:
                out.append(proc)
        except psutil.Error:  # gone meanwhile
            continue
    return out


def _ray_processes() -> list[psutil.Process]:
    out = []
    for proc in psutil.Process().children(recursive=True):
        try:
            if "ray" in " ".join(proc.cmdline()) and proc.status() != psutil.STATUS_ZOMBIE:
                out.append(proc)
        except psutil.Error:
            continue
    return out


def _progress(*roots: Path) -> tuple[int, int, int]:
    """(files, bytes) under ``roots`` (metrics rows, checkpoints, evaluations, reports) and the whole
    CPU seconds our tasks' workers (``ray::tog-*``) have used: what grows while a sweep works."""
    sizes = []
    for root in roots:
        # os.walk passes over a directory that goes while it looks (a checkpoint's .tmp- folder renamed
        # into place, an old checkpoint removed), where Path.rglob raises
        for folder, _, files in os.walk(root):
            for name in files:
                try:
                    sizes.append(os.stat(os.path.join(folder, name)).st_size)
                except FileNotFoundError:
                    continue
    cpu = 0.0
    for proc in psutil.Process().children(recursive=True):
        try:
            argv = proc.cmdline()  # once: a worker killed between two reads has no command line
            if argv and argv[0].startswith("ray::tog-"):
                times = proc.cpu_times()
                cpu += times.user + times.system
        except psutil.Error:  # gone meanwhile
            continue
    return len(sizes), sum(sizes), int(cpu)


def sweep_while_progressing(sweep: Callable[[], object], *roots: Path, stall_s: float = STALL_S):
    """``sweep()`` in a thread, waited for as long as it progresses (``_progress`` of ``roots``
    changes at least every ``stall_s``); its result. A stalled sweep fails the test, its Ray shut
    down first (the waiting sweep then returns or raises)."""
    import ray

    result: dict = {}

    def target() -> None:
        try:
            result["value"] = sweep()
        except BaseException as exc:  # re-raised in the test's thread
            result["error"] = exc

    thread = threading.Thread(target=target, name="tog-test-sweep", daemon=True)
    thread.start()
    try:
        seen, since = _progress(*roots), time.monotonic()
        while thread.is_alive():
            thread.join(0.5)
            now = _progress(*roots)
            if now != seen:
                seen, since = now, time.monotonic()
            elif time.monotonic() - since > stall_s:
                pytest.fail(f"the sweep made no progress for {stall_s:.0f} s (files, bytes, worker CPU s: {seen})")
    except BaseException:  # a stall, or the wait itself failing: Ray goes down with the test
        ray.shutdown()
        thread.join(60.0)
        raise
    if "error" in result:
        raise result["error"]
    return result["value"]


def _wait_ray_gone() -> None:
    """Wait until no Ray process of this run is left, for as long as their number keeps falling."""
    left, since = len(_ray_processes()), time.monotonic()
    while left:
        time.sleep(0.2)  # not a wait: the interval between looks at the process table
        now = len(_ray_processes())
        if now < left:
            left, since = now, time.monotonic()
        elif time.monotonic() - since > 20.0:
            pytest.fail(f"Ray processes left after ray.shutdown(): {[p.cmdline()[:2] for p in _ray_processes()]}")


@pytest.fixture()
def ray_options():
    """A local Ray of 1 CPU with its session folder in a short temporary path (Ray's sockets live
    there); after the test, no Ray process of this run may be left."""
    temp = tempfile.mkdtemp(prefix="tog-ray-")
    try:
        yield RayOptions(local_cpus=1, cpus_per_run=1, max_retries=2, object_store_mb=80, temp_dir=temp)
        _wait_ray_gone()
    finally:
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.timeout(900)  # a backstop only: the sweep is waited for while it progresses (STALL_S)
def test_the_grid_on_a_local_ray_gives_the_reports_of_the_grid_run_in_process(tmp_path, ray_options):
    arms = _arms(tmp_path)
    specs = grid(registry=REGISTRY)
    local = run_in_process(specs, RunPaths(arms, tmp_path / "runs_local"), SETTINGS, tmp_path / "local")
    ray = sweep_while_progressing(
        lambda: run_on_ray(specs, RunPaths(arms, tmp_path / "runs_ray"), SETTINGS, ray_options, tmp_path / "ray"),
        tmp_path / "runs_ray", tmp_path / "ray")
    keys = ["joint/s0", "joint/s1", "vae_d2/s0", "vae_d2/s1"]
    assert list(local.written) == keys and sorted(ray.written) == keys and not ray.failed and not ray.refused
    for spec in specs:
        a, b = read_report(spec, tmp_path / "local"), read_report(spec, tmp_path / "ray")
        assert comparable(a) == comparable(b), spec.key
        assert a["arm"] == spec.arm and a["seed"] == spec.seed and a["demonstrations"] == 0
        assert a["run_env_steps"] == a["budget_env_steps"] == 12 * 8 * ITERATIONS
        for name in ("best/model.safetensors", "config.yaml"):
            assert (spec.report_dir(tmp_path / "local") / name).read_bytes() == \
                (spec.report_dir(tmp_path / "ray") / name).read_bytes(), (spec.key, name)
    # the seeds differ: the two runs of an arm are not the same run
    assert read_report(specs[0], tmp_path / "local")["weights_sha256"] != \
        read_report(specs[1], tmp_path / "local")["weights_sha256"]
    # a second sweep finds every run reported: nothing is dispatched, Ray is not even started
    again = run_on_ray(specs, RunPaths(arms, tmp_path / "runs_ray"), SETTINGS, ray_options, tmp_path / "ray")
    assert again.written == () and sorted(again.done) == keys


def test_a_runs_bundle_holds_its_report_config_gzip_metrics_and_policy_only_weights(tmp_path):
    arms = _arms(tmp_path)
    spec = RunSpec("vae_d2", 1)
    reports = tmp_path / "docs" / "results" / "arms"
    run_in_process([spec], RunPaths(arms, tmp_path / "runs"), SETTINGS, reports)
    folder, run_dir = spec.report_dir(reports), spec.run_dir(tmp_path / "runs")
    report = json.loads((folder / "report.json").read_text())
    assert report["files"] == {"config": "config.yaml", "metrics": "metrics.csv.gz", "checkpoint": "best"}
    assert report["config"] == str((arms / "vae_d2.yaml").resolve())
    assert report["trials"] == 12 and report["training"]["seed"] == 1 and len(report["weights_sha256"]) == 64
    [segment] = report["training_segments"]
    assert segment["started_at_env_steps"] == 0 and "commit" in segment
    assert report["validation"]["last_iteration"] == ITERATIONS
    assert yaml.safe_load((folder / "config.yaml").read_text())["seed"] == 1
    assert gzip.decompress((folder / "metrics.csv.gz").read_bytes()) == (run_dir / "metrics.csv").read_bytes()
    files = sorted(str(p.relative_to(folder / "best")) for p in (folder / "best").rglob("*") if p.is_file())
    assert "model.safetensors" in files and "meta.json" in files
    assert not any("training_state" in f or "optimizer" in f for f in files)  # no optimizer, RNG or env state
    assert (run_dir / "best" / "training_state" / "optimizer.pt").is_file()  # the run keeps it, git does not
    load_checkpoint(folder / "best")  # the export loads as a policy
    # results.md draws its learning curves from the committed metrics and links them
    text = results_doc.write(tmp_path / "docs", {"vae_d2": (1,)}, arms).read_text()
    for table in results_doc.TABLES:
        drawn = table.key in ("action_space", "latent_dims", "object_category")  # vae_d2 is a row of each
        assert (tmp_path / "docs" / results_doc.figure_name(table)).is_file() == drawn
        assert (f"]({results_doc.figure_name(table)})" in text) == drawn
    assert "1 of 1 planned runs are reported" in text and "| 1 of 1 |" in text


@pytest.mark.timeout(900)  # a backstop only: the sweep is waited for while it progresses (STALL_S)
def test_a_worker_killed_mid_run_is_retried_and_resumes_and_the_sweep_completes(tmp_path, ray_options):
    iterations = KILL_RUN_ITERATIONS
    arms = _arms(tmp_path, iterations)
    paths = RunPaths(arms, tmp_path / "runs")
    specs = [RunSpec("joint", 0), RunSpec("vae_d2", 0)]
    killed: list[int] = []
    swept = threading.Event()

    def kill_mid_run():
        """SIGKILL the first run's worker as soon as its checkpoint at iteration 2 is complete (the
        worker found while it trains towards it, so the kill follows the checkpoint at once)."""
        checkpoint = specs[0].run_dir(paths.runs) / "checkpoints" / "iter_000002" / "training_state" / "trainer.json"
        workers: list[psutil.Process] = []
        while not swept.is_set() and not workers:
            workers = _processes_titled("ray::tog-joint-s0")  # Ray names a task's worker after the task
            swept.wait(0.05)
        while not swept.is_set():
            if checkpoint.is_file():
                os.kill(workers[0].pid, signal.SIGKILL)
                killed.append(workers[0].pid)
                return
            swept.wait(0.005)

    killer = threading.Thread(target=kill_mid_run, daemon=True)
    killer.start()
    try:
        outcome = sweep_while_progressing(lambda: run_on_ray(specs, paths, SETTINGS, ray_options, tmp_path / "docs"),
                                          paths.runs, tmp_path / "docs")
    finally:
        swept.set()
        killer.join(timeout=5)
    assert killed, "the worker was not killed"
    assert sorted(outcome.written) == ["joint/s0", "vae_d2/s0"] and not outcome.failed
    report = read_report(specs[0], tmp_path / "docs")
    first, resumed = report["training_segments"]  # killed, then resumed from a checkpoint, not started over
    assert first["started_at_env_steps"] == 0 and 0 < resumed["started_at_env_steps"] < 12 * 8 * iterations
    assert report["run_env_steps"] == 12 * 8 * iterations
    # the resumed run is the run an uninterrupted one would have been
    straight = run_one(specs[0], RunPaths(arms, tmp_path / "straight"), SETTINGS, log=lambda _: None)
    assert comparable({k: v for k, v in straight.report.items() if k != "training_segments"}) == \
        comparable({k: v for k, v in report.items() if k != "training_segments"})


def test_a_run_trained_or_reported_from_another_config_is_refused_and_left_as_it_was(tmp_path):
    arms = _arms(tmp_path)
    paths, docs = RunPaths(arms, tmp_path / "runs"), tmp_path / "docs"
    spec = RunSpec("vae_d2", 0)
    run_in_process([spec], paths, SETTINGS, docs)
    report = (spec.report_dir(docs) / "report.json").read_bytes()
    (arms / "vae_d2.yaml").write_text(yaml.safe_dump({**TOY_ARM, "ppo": {**TOY_ARM["ppo"], "clip_coef": 0.1}}))
    outcome = run_in_process([spec], paths, SETTINGS, docs)
    assert list(outcome.refused) == ["vae_d2/s0"] and outcome.written == ()
    assert "ppo.clip_coef: 0.2 -> 0.1" in outcome.refused["vae_d2/s0"] and "delete" in outcome.refused["vae_d2/s0"]
    assert (spec.report_dir(docs) / "report.json").read_bytes() == report
    # without its committed report, the run directory itself refuses the changed config
    shutil.rmtree(spec.report_dir(docs))
    outcome = run_in_process([spec], paths, SETTINGS, docs)
    assert "was trained from another config" in outcome.refused["vae_d2/s0"]
    assert yaml.safe_load((spec.run_dir(paths.runs) / "train.yaml").read_text())["ppo"]["clip_coef"] == 0.2


def test_a_grasp_env_run_of_the_recipe_goes_through_the_sweep_with_its_six_cells(tmp_path):
    """The no-category arm's own config, shrunk to 2 iterations of 4 envs: train, evaluate, bundle."""
    from tog_sim.config import to_dict

    arms = tmp_path / "arms"
    arms.mkdir()
    cfg = to_dict(RunSpec("vae_d2_no_category", 0).config())
    cfg.update(num_envs=4, total_env_steps=4 * 16 * 2, checkpoint_every=1, validation_every=2, validation_trials=6,
               validation_envs=6, physics_threads=1, update_torch_threads=1)
    cfg["ppo"].update(horizon=16, num_minibatches=2)
    (arms / "vae_d2_no_category.yaml").write_text(yaml.safe_dump(cfg))
    spec, reports = RunSpec("vae_d2_no_category", 1), tmp_path / "docs" / "results" / "arms"
    outcome = run_in_process([spec], RunPaths(arms, tmp_path / "runs"), EvalSettings(6, 0, 6), reports)
    assert outcome.written == ("vae_d2_no_category/s1",)
    report = read_report(spec, reports)
    assert sorted(report["cells"]) == ["flashlight/handoff", "flashlight/use", "hammer/handoff", "hammer/use",
                                       "light_bulb/handoff", "light_bulb/use"]
    assert report["demonstrations"] == 0 and report["seed"] == 1 and report["env_kind"] == "grasp"
    assert report["budget_env_steps"] == report["run_env_steps"] == 128
    committed = yaml.safe_load((spec.report_dir(reports) / "config.yaml").read_text())
    assert committed["env"]["observe_object_category"] is False and committed["env"]["observation"] == "paper"
    meta = json.loads((spec.report_dir(reports) / "best" / "meta.json").read_text())
    assert "object_onehot" not in [name for name, *_ in meta["observation_layout"]]
