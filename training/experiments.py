"""The paper's three tables by PPO alone, across seeds: run the sweep, then write docs/results.md.

    python -m training.experiments                       # make experiments: every (arm, seed) run, on a local Ray
    python -m training.experiments --arms joint vae_d2 --seeds 0
    RAY_ADDRESS=ray://head:10001 python -m training.experiments   # or --ray-address: on a Ray cluster
    python -m training.experiments --no-ray              # the same runs in this process, one after another
    python -m training.experiments --plan                # each run: done, its latest checkpoint, or not started
    python -m training.experiments --report-only         # regenerate the docs from the committed reports

The grid is ``training.arms.ARMS`` (8 arms, 19 runs); each run is ``training.arm_run.run_one``
(train to the budget, resuming; evaluate best/; bundle its report, config, metrics and weights),
dispatched by ``training.sweep`` as a Ray task, or in this process without Ray. A run already
reported with its config is not run again; a stopped sweep started again resumes each unfinished
run from its latest checkpoint. Then ``docs/results.md`` is regenerated from every committed
report (``training.results_doc``), and ``docs/results_imitation.md`` from the imitation recipe's
(``training.experiments_imitation``, which also trains those arms).

The last line printed is JSON: the runs written, already done, refused and failed. Exit status 1
when a run was refused (its run directory or committed report is of another config) or failed.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from training.arm_run import EvalSettings, RunPaths, latest_checkpoint_state
from training.arms import ARMS, ARMS_DIR, RUNS_DIR, grid
from training.sweep import RayOptions, SweepOutcome, ray_available, run_in_process, run_on_ray, split_done

DOCS_DIR = Path(__file__).resolve().parents[1] / "docs"


def write_docs(docs: Path, registry=ARMS, arms_dir: Path = ARMS_DIR, imitation: bool = True) -> Path:
    """Regenerate docs/results.md (and, with ``imitation``, docs/results_imitation.md); returns results.md."""
    from training import results_doc

    path = results_doc.write(docs, registry, arms_dir)
    if imitation:
        from training import experiments_imitation

        experiments_imitation.write_results(docs)
    return path


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--arms", nargs="+", default=None, help=f"arms to run (default: all: {' '.join(ARMS)})")
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="only these seeds of each arm")
    p.add_argument("--arms-dir", type=Path, default=ARMS_DIR, help="folder of the arms' configs")
    p.add_argument("--runs", type=Path, default=RUNS_DIR, help="folder of the run directories (on a cluster: "
                   "a path every node sees, so a retried run resumes)")
    p.add_argument("--docs", type=Path, default=DOCS_DIR, help="docs folder (results.md, results/arms/)")
    p.add_argument("--trials", type=int, default=EvalSettings.trials, help="evaluation trials per run")
    p.add_argument("--seed", type=int, default=EvalSettings.seed, help="evaluation seed")
    p.add_argument("--num-envs", type=int, default=EvalSettings.num_envs, help="envs stepped in parallel when evaluating")
    p.add_argument("--no-ray", action="store_true", help="run the grid in this process, one run after another")
    p.add_argument("--ray-address", default=None,
                   help="a Ray cluster (ray://host:10001, host:6379); default $RAY_ADDRESS, else a local Ray")
    p.add_argument("--local-cpus", type=int, default=RayOptions.local_cpus, help="CPUs of the local Ray")
    p.add_argument("--cpus-per-run", type=int, default=RayOptions.cpus_per_run, help="CPUs each run asks Ray for")
    p.add_argument("--retries", type=int, default=RayOptions.max_retries,
                   help="times Ray restarts a run whose worker died (it resumes)")
    p.add_argument("--plan", action="store_true", help="print each run's state and run nothing")
    p.add_argument("--report-only", action="store_true", help="only regenerate the docs from the committed reports")
    return p


def main(argv: list[str] | None = None, registry=ARMS) -> SweepOutcome:
    """The command line (see the module docstring); ``registry``: the grid (tests pass a small one)."""
    args = _parser().parse_args(argv)
    try:
        specs = grid(args.arms, args.seeds, registry)
    except ValueError as err:
        from training.experiments_imitation import arm_configs

        legacy = sorted(set(args.arms or ()) & set(arm_configs()))
        hint = (f" ({', '.join(legacy)}: arm(s) of the imitation recipe's experiments, run by "
                f"`python -m training.experiments_imitation --arms {' '.join(legacy)}`)") if legacy else ""
        raise SystemExit(f"{err}{hint}") from None
    paths = RunPaths(args.arms_dir, args.runs)
    reports = args.docs / "results" / "arms"
    settings = EvalSettings(args.trials, args.seed, args.num_envs)
    if args.plan:
        todo, done, refused = split_done(specs, paths, reports)
        started = {s.key: latest_checkpoint_state(s.run_dir(paths.runs)) for s in todo}
        print(json.dumps({"to_run": {key: state or "not started" for key, state in started.items()},
                          "done": [s.key for s in done], "refused": refused}))
        return SweepOutcome(done=tuple(s.key for s in done), refused=refused)
    outcome = SweepOutcome()
    if not args.report_only:
        address = args.ray_address or os.environ.get("RAY_ADDRESS") or None
        if args.no_ray or not ray_available():
            if not args.no_ray:
                print("sweep: ray is not installed (make setup installs it); the runs go in this process", flush=True)
            outcome = run_in_process(specs, paths, settings, reports)
        else:
            options = RayOptions(address=address, local_cpus=args.local_cpus, cpus_per_run=args.cpus_per_run,
                                 max_retries=args.retries)
            outcome = run_on_ray(specs, paths, settings, options, reports)
    path = write_docs(args.docs, registry, args.arms_dir)
    print(json.dumps({"results": str(path), "written": list(outcome.written), "done": list(outcome.done),
                      "refused": outcome.refused, "failed": outcome.failed}))
    if outcome.refused or outcome.failed:
        raise SystemExit(f"{len(outcome.refused)} run(s) refused, {len(outcome.failed)} failed: "
                         + ", ".join(sorted(outcome.refused) + sorted(outcome.failed)))
    return outcome


if __name__ == "__main__":
    main()
