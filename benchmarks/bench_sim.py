"""Simulation throughput of the batched grasp env against plain mj_step on the same model.

    python benchmarks/bench_sim.py [--num-envs 256] [--threads 2] [--steps 40] [--repeats 3]

Measures, in one run and on the same model and envs:
- env: BatchedGraspEnv.step (OSC, hand decoding, physics substeps, observation, reward,
  auto-reset) driven by the scripted grasp, so hand-object contacts are exercised; the
  policy's own time is not counted;
- bound: plain ``mj_step(nstep=substeps)`` on the same 256 MjData, split over the same number
  of threads (mj_step releases the GIL), from the same states;
and runs the scripted-grasp acceptance check at exactly the same physics settings, so a
faster but unstable setting cannot pass. Prints human-readable lines, then one JSON object
as the last line. Figures are medians over ``--repeats``.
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

from tog_sim.env import BatchedGraspEnv, EnvConfig  # noqa: E402
from tog_sim.objects import OBJECT_NAMES  # noqa: E402
from tog_sim.scripted import ScriptedGrasp, acceptance_check  # noqa: E402


def measure_env(env: BatchedGraspEnv, policy: ScriptedGrasp, obs: np.ndarray, steps: int) -> tuple[float, np.ndarray]:
    """Wall seconds spent in env.step over ``steps`` control steps (policy time excluded)."""
    spent = 0.0
    for _ in range(steps):
        actions = policy.act(obs)
        start = time.perf_counter()
        obs, *_ = env.step(actions)
        spent += time.perf_counter() - start
    return spent, obs


def measure_bound(model: mujoco.MjModel, datas: list, substeps: int, steps: int, threads: int) -> float:
    """Wall seconds of plain mj_step(nstep=substeps) on every data, ``steps`` times, on threads."""
    chunks = np.array_split(np.arange(len(datas)), threads)

    def run(rows):
        for _ in range(steps):
            for i in rows:
                mujoco.mj_step(model, datas[i], nstep=substeps)

    start = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(run, chunks))
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=40, help="control steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warmup-steps", type=int, default=50, help="steps before timing (reach the grasp)")
    args = parser.parse_args(argv)

    cfg = EnvConfig()
    env = BatchedGraspEnv(cfg, args.num_envs, num_threads=args.threads)
    policy = ScriptedGrasp(env)
    obs = env.reset(np.arange(args.num_envs))
    _, obs = measure_env(env, policy, obs, args.warmup_steps)

    control_dt = 1.0 / cfg.control_hz
    env_rates, bound_rates = [], []
    for _ in range(args.repeats):
        env_s, obs = measure_env(env, policy, obs, args.steps)
        env_rates.append(args.num_envs * args.steps * control_dt / env_s)
        copies = []
        for d in env.datas:
            c = mujoco.MjData(env.model)
            mujoco.mj_copyData(c, env.model, d)
            copies.append(c)
        bound_s = measure_bound(env.model, copies, cfg.substeps, args.steps, args.threads)
        bound_rates.append(args.num_envs * args.steps * control_dt / bound_s)
        print(f"repeat: env {env_rates[-1]:.0f} sim-s/s, bound {bound_rates[-1]:.0f} sim-s/s", flush=True)
    env.close()

    sim_rate = statistics.median(env_rates)
    bound_rate = statistics.median(bound_rates)
    stability = acceptance_check(cfg)
    for row in stability:
        print(
            f"scripted grasp {row['object']:>10s} {row['intent']:>7s}: success={row['success']} "
            f"min lift over hold {row['min_lift_last_hold_m']:.3f} m, max penetration {row['max_penetration_mm']:.2f} mm"
        )
    p = cfg.physics
    result = {
        "num_envs": args.num_envs,
        "threads": args.threads,
        "control_hz": cfg.control_hz,
        "physics_dt": p.timestep_s,
        "substeps": cfg.substeps,
        "cone": p.cone,
        "solver": p.solver,
        "integrator": p.integrator,
        "iterations": p.iterations,
        "ls_iterations": p.ls_iterations,
        "objects_on_table": len(OBJECT_NAMES),
        "env_steps_per_s": round(sim_rate / control_dt, 1),
        "sim_seconds_per_wall_second": round(sim_rate, 1),
        "bound_sim_seconds_per_wall_second": round(bound_rate, 1),
        "ratio_to_bound": round(sim_rate / bound_rate, 3),
        "scripted_grasp_all_pass": all(r["success"] for r in stability),
        "scripted_grasp_max_penetration_mm": max(r["max_penetration_mm"] for r in stability),
        "scripted_grasp": {f"{r['object']}/{r['intent']}": r["success"] for r in stability},
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
