"""The sweep's (arm, seed) grid, dispatched: each run a Ray task, or each run in this process.

- **A local Ray** (the default): started here with ``RayOptions.local_cpus`` CPUs (2: one training
  at a time, each run asks for ``cpus_per_run`` = 2, its physics threads), no dashboard and a small
  object store, and stopped when the sweep ends.
- **A Ray cluster** (``RayOptions.address``: ``ray://head:10001`` through Ray Client, or
  ``head:6379`` from a node of the cluster): the runs spread over its nodes, as many at a time as
  their CPUs allow. Every node needs this checkout at the same path, set up (``make setup``), with
  the cluster started from it (``source scripts/env.sh && ray start ...``); the run directories
  (``--runs``) should be on storage every node sees, so a run retried on another node resumes
  instead of starting over.
- **In this process** (no Ray installed, or ``--no-ray``): the same runs one after another.

Each task is ``training.arm_run.run_one``: a resumable training run in its own run directory. A
worker killed mid-run is retried by Ray (``max_retries``) and resumes from the run's latest
checkpoint; a stopped sweep started again does the same. A run whose report is committed with the
same config is done and not dispatched at all. The bundles (report, config, metrics, best weights)
come back to this process, which alone writes them under the reports folder.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from training.arm_run import ArmConfigChanged, EvalSettings, RunPaths, config_differences, run_one
from training.arms import REPO, REPORTS_DIR, RunSpec
from training.run_bundle import CONFIG, RunBundle, read_report, write_bundle


@dataclass(frozen=True)
class RayOptions:
    """Where and how the runs go as Ray tasks."""

    address: str | None = None
    """A cluster to send the runs to (``ray://host:10001``, ``host:6379``); None: a local Ray on this
    machine, started for the sweep and stopped after it."""
    local_cpus: int = 2
    """CPUs the local Ray may use (with cpus_per_run 2: one training at a time)."""
    cpus_per_run: int = 2
    """CPUs each run asks for (its physics and update threads)."""
    max_retries: int = 3
    """Times Ray restarts a run whose worker died (each resumes from its latest checkpoint)."""
    object_store_mb: int = 128
    """The local Ray's object store (the runs return their bundles, about 2 MB each, through it)."""
    temp_dir: str | None = None
    """The local Ray's session folder (None: Ray's default); keep it short, Ray's sockets live there."""


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did, by run key (``<arm>/s<seed>``)."""

    written: tuple[str, ...] = ()
    """Runs whose bundle this sweep wrote."""
    done: tuple[str, ...] = ()
    """Runs already reported with the same config: not dispatched."""
    refused: dict[str, str] = field(default_factory=dict)
    """Runs whose run directory or committed report is of another config (the reason)."""
    failed: dict[str, str] = field(default_factory=dict)
    """Runs whose task failed after its retries (the error)."""


def committed_config_change(spec: RunSpec, paths: RunPaths, reports: Path) -> str | None:
    """Why ``spec``'s committed report is not of the config the run resolves to now, or None."""
    from training.config import load_train_config

    committed = spec.report_dir(reports) / CONFIG
    if not committed.is_file():
        return None
    diffs = config_differences(load_train_config(committed), spec.config(paths.arms_dir))
    if not diffs:
        return None
    return (f"{committed} is of another config ({'; '.join(diffs[:4])}). Nothing was changed: delete "
            f"{spec.report_dir(reports)} and {spec.run_dir(paths.runs)} to retrain it, or restore its config.")


def split_done(specs: Sequence[RunSpec], paths: RunPaths, reports: Path) -> tuple[list[RunSpec], list[RunSpec], dict[str, str]]:
    """(to run, done, refused): a run is done when its report is committed with the config it
    resolves to now; refused when its committed report is of another config."""
    todo, done, refused = [], [], {}
    for spec in specs:
        change = committed_config_change(spec, paths, reports)
        if change:
            refused[spec.key] = change
        elif read_report(spec, reports) is not None:
            done.append(spec)
        else:
            todo.append(spec)
    return todo, done, refused


def run_in_process(specs: Sequence[RunSpec], paths: RunPaths, settings: EvalSettings, reports: Path = REPORTS_DIR,
                   log: Callable[[str], None] = print) -> SweepOutcome:
    """The grid in this process, one run after another (see the module docstring)."""
    todo, done, refused = split_done(specs, paths, reports)
    written = []
    for spec in todo:
        log(f"sweep: {spec.key} (in this process)")
        try:
            bundle = run_one(spec, paths, settings, log)
        except ArmConfigChanged as err:
            refused[spec.key] = str(err)
            continue
        write_bundle(bundle, reports)
        written.append(spec.key)
    return SweepOutcome(tuple(written), tuple(s.key for s in done), refused)


def sweep_task(spec: RunSpec, paths: RunPaths, settings: EvalSettings) -> RunBundle:
    """The body of a run's Ray task (a module-level function, so workers import it by name)."""
    return run_one(spec, paths, settings)


def _ray_init(options: RayOptions) -> None:
    """Workers import training.* from this checkout (a cluster's nodes have it at the same path).

    A local Ray's workers are this machine's processes with this process's environment: the
    checkout goes on their import path through the job's code search path, so a run takes the
    worker Ray starts with it (a runtime environment would start another one per run, and its
    agent would set it up: 4 s more to the first run under load, measured). A cluster's workers
    get the path through a runtime environment, the one way to reach them."""
    import ray
    from ray.job_config import JobConfig

    if options.address is None:
        ray.init(address="local", num_cpus=options.local_cpus, num_gpus=0, include_dashboard=False,
                 object_store_memory=options.object_store_mb * 2**20, _temp_dir=options.temp_dir,
                 job_config=JobConfig(code_search_path=[str(REPO)]))
    else:
        pythonpath = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
        ray.init(address=options.address, runtime_env={"env_vars": {"PYTHONPATH": pythonpath}})


def run_on_ray(specs: Sequence[RunSpec], paths: RunPaths, settings: EvalSettings, options: RayOptions = RayOptions(),
               reports: Path = REPORTS_DIR, log: Callable[[str], None] = print) -> SweepOutcome:
    """The grid as Ray tasks (see the module docstring); each bundle is written as its run ends."""
    import ray
    from ray.exceptions import RayError

    todo, done, refused = split_done(specs, paths, reports)
    written, failed = [], {}
    if not todo:
        return SweepOutcome((), tuple(s.key for s in done), refused)
    where = options.address or f"a local Ray ({options.local_cpus} CPUs)"
    log(f"sweep: {len(todo)} run(s) on {where}, {options.cpus_per_run} CPUs each: {', '.join(s.key for s in todo)}")
    _ray_init(options)
    try:
        task = ray.remote(num_cpus=options.cpus_per_run, max_retries=options.max_retries,
                          retry_exceptions=False)(sweep_task)
        pending = {task.options(name=f"tog-{s.arm}-s{s.seed}").remote(s, paths, settings): s for s in todo}
        while pending:
            [ready], _ = ray.wait(list(pending), num_returns=1)
            spec = pending.pop(ready)
            try:
                bundle = ray.get(ready)
            except ArmConfigChanged as err:  # raised in the task: Ray's error is an instance of it too
                refused[spec.key] = str(getattr(err, "cause", None) or err)
                continue
            except RayError as err:
                failed[spec.key] = f"{type(err).__name__}: {getattr(err, 'cause', None) or err}".splitlines()[0]
                log(f"sweep: {spec.key} failed: {err}")
                continue
            write_bundle(bundle, reports)
            written.append(spec.key)
            log(f"sweep: {spec.key} done ({len(written)} of {len(todo)})")
    finally:
        ray.shutdown()
    return SweepOutcome(tuple(written), tuple(s.key for s in done), refused, failed)


def ray_available() -> bool:
    """Whether ``ray`` can be imported here."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None
