"""Simulation throughput of the batched grasp env against plain mj_step on the same model.

    python benchmarks/bench_sim.py [--num-envs 256] [--threads 2] [--steps 25] [--repeats 5] [--compare]
                                   [--randomization off|paper|robust]

Measures, in one run and on the same model and envs:
- env: BatchedGraspEnv.step (OSC, hand decoding, physics substeps, observation, reward,
  auto-reset) driven by the scripted grasp, so hand-object contacts are exercised; the
  policy's own time is not counted;
- bound: plain ``mj_step(nstep=substeps)`` on the same 256 MjData, each with its env's own model
  (one shared model, or per-env copies when physics is randomized), split over the same number
  of threads (mj_step releases the GIL), from the same states;
- cpu_share_*: process CPU seconds / (wall seconds x threads) during each measurement; well
  below 1 means the cores were busy with other work and the wall-clock figures are low;
  *_per_cpu_second: the same rates per process CPU second (robust to other load; times the
  number of free cores estimates the wall rate on an idle machine);
and runs the scripted-grasp acceptance check at exactly the same physics settings, so a
faster but unstable setting cannot pass. ratio_to_bound is the median of the per-repeat
ratios (env and bound timed back to back), which is robust to load that changes between repeats. Prints human-readable lines, then one JSON object
as the last line. Figures are medians over ``--repeats``.

``--randomization PROFILE`` (default off) runs the env with that domain-randomization profile
(``tog_sim.randomization``: per-env model copies, physics redrawn and ``mj_setConst`` at every
auto-reset, observation and action noise), so its cost shows in the env rate; the scripted-grasp
check then runs under the same profile. The JSON names the profile (``randomization``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "ros2_ws" / "src" / "tog_sim"))

from tog_sim.config import override  # noqa: E402
from tog_sim.env import BatchedGraspEnv, EnvConfig  # noqa: E402
from tog_sim.objects import OBJECT_NAMES  # noqa: E402
from tog_sim.randomization import PROFILES  # noqa: E402
from tog_sim.scripted import ScriptedGrasp, acceptance_check  # noqa: E402


def measure_env(env: BatchedGraspEnv, policy: ScriptedGrasp, obs: np.ndarray, steps: int):
    """Wall and process-CPU seconds spent in env.step over ``steps`` control steps (policy excluded)."""
    spent, cpu = 0.0, 0.0
    for _ in range(steps):
        actions = policy.act(obs)
        start, start_cpu = time.perf_counter(), time.process_time()
        obs, *_ = env.step(actions)
        spent += time.perf_counter() - start
        cpu += time.process_time() - start_cpu
    return spent, cpu, obs


def measure_bound(models: list, datas: list, substeps: int, steps: int, threads: int) -> float:
    """Wall seconds of plain mj_step(nstep=substeps) on every data (with models[i]), ``steps`` times, on threads."""
    chunks = np.array_split(np.arange(len(datas)), threads)

    def run(rows):
        for _ in range(steps):
            for i in rows:
                mujoco.mj_step(models[i], datas[i], nstep=substeps)

    start, start_cpu = time.perf_counter(), time.process_time()
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(run, chunks))
    return time.perf_counter() - start, time.process_time() - start_cpu


def measure(cfg: EnvConfig, num_envs: int, threads: int, steps: int, repeats: int, warmup: int) -> dict:
    """Env and bound rates (median sim-s per wall-s over repeats) and the stability check for ``cfg``."""
    env = BatchedGraspEnv(cfg, num_envs, num_threads=threads)
    policy = ScriptedGrasp(env)
    obs = env.reset(np.arange(num_envs))
    _, _, obs = measure_env(env, policy, obs, warmup)
    control_dt = 1.0 / cfg.control_hz
    env_rates, bound_rates, env_util, bound_util, env_cpu_rates, bound_cpu_rates = [], [], [], [], [], []
    for _ in range(repeats):
        env_s, env_cpu, obs = measure_env(env, policy, obs, steps)
        env_rates.append(num_envs * steps * control_dt / env_s)
        env_util.append(env_cpu / (env_s * threads))
        env_cpu_rates.append(num_envs * steps * control_dt / env_cpu)
        copies = []
        for d in env.datas:
            c = mujoco.MjData(env.model)
            mujoco.mj_copyData(c, env.model, d)
            copies.append(c)
        bound_s, bound_cpu = measure_bound(env.models, copies, cfg.substeps, steps, threads)
        bound_rates.append(num_envs * steps * control_dt / bound_s)
        bound_util.append(bound_cpu / (bound_s * threads))
        bound_cpu_rates.append(num_envs * steps * control_dt / bound_cpu)
    env.close()
    sim_rate, bound_rate = statistics.median(env_rates), statistics.median(bound_rates)
    stability = acceptance_check(cfg)
    p = cfg.physics
    return {
        "randomization": cfg.randomization.profile,
        "num_envs": num_envs,
        "threads": threads,
        "control_hz": cfg.control_hz,
        "physics_dt": p.timestep_s,
        "substeps": cfg.substeps,
        "cone": p.cone,
        "solver": p.solver,
        "integrator": p.integrator,
        "iterations": p.iterations,
        "ls_iterations": p.ls_iterations,
        "sleep": p.sleep,
        "objects_on_table": len(OBJECT_NAMES),
        "env_steps_per_s": round(sim_rate / control_dt, 1),
        "sim_seconds_per_wall_second": round(sim_rate, 1),
        "bound_sim_seconds_per_wall_second": round(bound_rate, 1),
        "ratio_to_bound": round(statistics.median(e / b for e, b in zip(env_rates, bound_rates)), 3),
        "repeats_sim_seconds_per_wall_second": [round(r, 1) for r in env_rates],
        "repeats_bound_sim_seconds_per_wall_second": [round(r, 1) for r in bound_rates],
        "cpu_share_env": round(statistics.median(env_util), 2),
        "cpu_share_bound": round(statistics.median(bound_util), 2),
        "sim_seconds_per_cpu_second": round(statistics.median(env_cpu_rates), 1),
        "bound_sim_seconds_per_cpu_second": round(statistics.median(bound_cpu_rates), 1),
        "scripted_grasp_all_pass": all(r["success"] for r in stability),
        "scripted_grasp_max_penetration_mm": max(r["max_penetration_mm"] for r in stability),
        "scripted_grasp": {f"{r['object']}/{r['intent']}": r["success"] for r in stability},
        "scripted_grasp_min_lift_m": {f"{r['object']}/{r['intent']}": r["min_lift_last_hold_m"] for r in stability},
    }


def _physics(timestep_s=0.004, cone="pyramidal", solver="Newton", iterations=20, sleep=False, **extra) -> dict:
    return {"physics": {"timestep_s": timestep_s, "cone": cone, "solver": solver, "iterations": iterations,
                        "ls_iterations": 8 if iterations >= 20 else 5, "sleep": sleep, **extra}}


COMPARE_SETTINGS: dict[str, dict] = {
    "dt0.002_20sub": _physics(timestep_s=0.002),
    "dt0.004_10sub": _physics(),
    "dt0.005_8sub": _physics(timestep_s=0.005),
    "dt0.008_5sub": _physics(timestep_s=0.008, contact_timeconst_s=0.016),
    "dt0.004_elliptic": _physics(cone="elliptic"),
    "dt0.004_CG": _physics(solver="CG"),
    "dt0.004_iter10": _physics(iterations=10),
    "dt0.004_sleep": _physics(sleep=True),
    "dt0.005_sleep": _physics(timestep_s=0.005, sleep=True),
    "dt0.005_sleep_iter10": _physics(timestep_s=0.005, sleep=True, iterations=10),
}
"""Physics settings compared by ``--compare`` (all at 25 Hz control); overrides of EnvConfig()."""


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=25, help="control steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=5, help="env and bound are timed alternately, medians reported")
    parser.add_argument("--warmup-steps", type=int, default=50, help="steps before timing (reach the grasp)")
    parser.add_argument("--compare", action="store_true", help="first compare the physics settings in COMPARE_SETTINGS")
    parser.add_argument("--randomization", default="off", choices=list(PROFILES),
                        help="domain-randomization profile of the env (tog_sim.randomization; default off)")
    args = parser.parse_args(argv)
    base = override(EnvConfig(), {"randomization": {"profile": args.randomization}})

    if args.compare:
        for name, changes in COMPARE_SETTINGS.items():
            cfg = override(base, {"control_hz": 25.0, **changes})
            r = measure(cfg, args.num_envs, args.threads, args.steps, args.repeats, args.warmup_steps)
            print(
                f"compare {name:>18s}: env {r['sim_seconds_per_wall_second']:6.1f} sim-s/s, bound "
                f"{r['bound_sim_seconds_per_wall_second']:6.1f}, ratio {r['ratio_to_bound']:.2f}; per CPU-s env "
                f"{r['sim_seconds_per_cpu_second']:6.1f} bound {r['bound_sim_seconds_per_cpu_second']:6.1f}; scripted grasp "
                f"{sum(r['scripted_grasp'].values())}/6, max penetration {r['scripted_grasp_max_penetration_mm']:.2f} mm",
                flush=True,
            )
    result = measure(base, args.num_envs, args.threads, args.steps, args.repeats, args.warmup_steps)
    print(
        f"randomization {result['randomization']}: env {result['sim_seconds_per_wall_second']} sim-s/s ({result['env_steps_per_s']} env-steps/s), bound "
        f"{result['bound_sim_seconds_per_wall_second']} sim-s/s, ratio {result['ratio_to_bound']}"
    )
    for key, ok in result["scripted_grasp"].items():
        print(f"scripted grasp {key}: success={ok}, min lift over the 2 s hold {result['scripted_grasp_min_lift_m'][key]} m")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
