"""Training throughput: env steps/s of full PPO iterations (collection + update) and where the time goes.

    python benchmarks/bench_train.py [--config training/configs/default.yaml] [--iterations 5]

Runs the given config (default: training/configs/default.yaml when the MuJoCo env is importable,
else the TEST ENV config training/configs/toy.yaml, and says so) for a warm-up iteration plus
``--iterations`` timed ones, then steps the same env alone with random actions as the baseline.
Last line: JSON with ``env_steps_per_s``, the shares of time in physics (env.step), policy
forward (collection) and update, and ``ratio_to_env_only`` (training / env-only throughput).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from training.config import load_train_config  # noqa: E402
from training.ppo import Trainer  # noqa: E402


def default_config() -> Path:
    """default.yaml when tog_sim.env imports, else the toy TEST ENV config."""
    try:
        import tog_sim.env  # noqa: F401
    except ImportError:
        return REPO / "training" / "configs" / "toy.yaml"
    return REPO / "training" / "configs" / "default.yaml"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default=None, help="training YAML (default: see module docstring)")
    parser.add_argument("--iterations", type=int, default=5, help="timed iterations after one warm-up")
    args = parser.parse_args(argv)
    path = Path(args.config) if args.config else default_config()
    config = load_train_config(path)
    trainer = Trainer(config)
    trainer.iterate()  # warm-up
    rows = [trainer.iterate() for _ in range(args.iterations)]
    total = sum(r["iteration_s"] for r in rows)
    steps = sum(config.num_envs * config.ppo.horizon for _ in rows)
    physics = sum(r["physics_s"] for r in rows)
    forward = sum(r["forward_s"] for r in rows)
    update = sum(r["update_s"] for r in rows)

    env = trainer.env
    rng = np.random.default_rng(0)
    env_steps = config.num_envs * config.ppo.horizon
    actions = rng.uniform(-1, 1, (config.ppo.horizon, config.num_envs, env.action_dim)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    env_only = env_steps / (time.perf_counter() - t0)

    result = {
        "env": config.env_kind if config.env_kind != "toy" else "toy (TEST ENV, not the MuJoCo sim)",
        "config": str(path.relative_to(REPO) if path.is_relative_to(REPO) else path),
        "num_envs": config.num_envs, "horizon": config.ppo.horizon, "iterations": args.iterations,
        "network": f"{config.network.rnn_type} {config.network.rnn_hidden}, in {list(config.network.input_mlp)}, "
                   f"out {list(config.network.mlp)}",
        "torch_threads": torch.get_num_threads(),
        "env_steps_per_s": steps / total,
        "physics_share": physics / total, "policy_forward_share": forward / total, "update_share": update / total,
        "other_share": max(0.0, 1.0 - (physics + forward + update) / total),
        "env_only_steps_per_s": env_only, "ratio_to_env_only": (steps / total) / env_only,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
