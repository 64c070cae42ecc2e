"""Training throughput: env steps/s of full PPO iterations (collection + update) and where the time goes.

    python benchmarks/bench_train.py [--config training/configs/paper_policy.yaml] [--iterations 5]
    python benchmarks/bench_train.py --config training/configs/paper_policy.yaml --iterations 4 \\
        --against update_side_by_side=false --rounds 3

Runs the given config (default: training/configs/paper_policy.yaml when the MuJoCo env is
importable, else the TEST ENV config training/configs/toy.yaml, and says so) for a warm-up
iteration plus ``--iterations`` timed ones, then steps the same env alone with random actions as
the baseline. Last line: JSON with ``env_steps_per_s``, the shares of time in physics (env.step),
policy forward (collection) and update, and ``ratio_to_env_only`` (training / env-only throughput).

``--against KEY=VALUE`` (a TrainConfig field, YAML value) builds a second trainer with that one
change and alternates the two for ``--rounds`` rounds, each round timing both and each one's env
alone, one JSON line per variant and round (``variant``: config or against), so that a change is
measured against its baseline under the same machine load.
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
import yaml  # noqa: E402

from training.config import TrainConfig, load_train_config, override_config  # noqa: E402
from training.ppo import Trainer  # noqa: E402


def default_config() -> Path:
    """paper_policy.yaml when tog_sim.env imports, else the toy TEST ENV config."""
    try:
        import tog_sim.env  # noqa: F401
    except ImportError:
        return REPO / "training" / "configs" / "toy.yaml"
    return REPO / "training" / "configs" / "paper_policy.yaml"


def env_only_rate(trainer: Trainer) -> float:
    """Env steps/s of the trainer's env stepped alone with random actions for one horizon."""
    config, env = trainer.config, trainer.env
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (config.ppo.horizon, config.num_envs, env.action_dim)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return config.num_envs * config.ppo.horizon / (time.perf_counter() - t0)


def timed(trainer: Trainer, iterations: int) -> dict:
    """``iterations`` training iterations, then the env alone: the figures of one measurement."""
    config = trainer.config
    rows = [trainer.iterate() for _ in range(iterations)]
    total = sum(r["iteration_s"] for r in rows)
    steps = config.num_envs * config.ppo.horizon * len(rows)
    physics, forward, update = (sum(r[k] for r in rows) for k in ("physics_s", "forward_s", "update_s"))
    env_only = env_only_rate(trainer)
    return {"env_steps_per_s": steps / total,
            "physics_share": physics / total, "policy_forward_share": forward / total, "update_share": update / total,
            "other_share": max(0.0, 1.0 - (physics + forward + update) / total),
            "env_only_steps_per_s": env_only, "ratio_to_env_only": (steps / total) / env_only}


def describe(config: TrainConfig, path: Path, iterations: int) -> dict:
    """The run's settings for the result line."""
    net = config.network
    return {"env": config.env_kind if config.env_kind != "toy" else "toy (TEST ENV, not the MuJoCo sim)",
            "config": str(path.relative_to(REPO) if path.is_relative_to(REPO) else path),
            "num_envs": config.num_envs, "horizon": config.ppo.horizon, "iterations": iterations,
            "network": f"{net.rnn_type} {net.rnn_hidden}, in {list(net.input_mlp)}, out {list(net.mlp)}, "
                       f"critic {net.critic}",
            "torch_threads": torch.get_num_threads(), "update_torch_threads": config.update_torch_threads,
            "update_side_by_side": config.update_side_by_side}


def against(config: TrainConfig, change: str) -> TrainConfig:
    """``config`` with one top-level field changed: ``KEY=VALUE``, the value read as YAML."""
    key, sep, value = change.partition("=")
    if not sep or key not in TrainConfig.__dataclass_fields__:
        raise SystemExit(f"--against wants KEY=VALUE with a TrainConfig field, got {change!r}")
    return override_config(config, **{key: yaml.safe_load(value)})


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default=None, help="training YAML (default: see module docstring)")
    parser.add_argument("--iterations", type=int, default=5, help="timed iterations after one warm-up")
    parser.add_argument("--against", default=None, metavar="KEY=VALUE",
                        help="also time the config with this one field changed, alternating (see docstring)")
    parser.add_argument("--rounds", type=int, default=3, help="alternations with --against")
    args = parser.parse_args(argv)
    path = Path(args.config) if args.config else default_config()
    config = load_train_config(path)
    trainer = Trainer(config)
    trainer.iterate()  # warm-up
    if args.against is None:
        print(json.dumps({**describe(config, path, args.iterations), **timed(trainer, args.iterations)}))
        return
    variants = {"config": trainer, "against": Trainer(against(config, args.against))}
    variants["against"].iterate()
    results: dict[str, list[dict]] = {name: [] for name in variants}
    for k in range(args.rounds):
        for name, t in variants.items():
            figures = timed(t, args.iterations)
            results[name].append(figures)
            print(json.dumps({"round": k + 1, "variant": name, **describe(t.config, path, args.iterations),
                              **figures}), flush=True)
    summary = {name: {key: [round(r[key], 3) for r in rows] for key in ("env_steps_per_s", "env_only_steps_per_s",
                                                                        "ratio_to_env_only", "update_share")}
               for name, rows in results.items()}
    print(json.dumps({**describe(config, path, args.iterations), "against": args.against, "rounds": summary}))


if __name__ == "__main__":
    main()
