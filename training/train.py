"""Train a policy: ``python -m training.train --config training/configs/<x>.yaml --run-dir runs/<name> [--resume]``.

The run directory holds ``train.yaml`` (the resolved config), ``metrics.csv`` (one row per
iteration), ``checkpoints/iter_NNNNNN/`` (periodic, the last few kept) and ``best/`` (the best
checkpoint on validation seeds, when validation is on). ``--resume`` continues exactly from
the latest checkpoint, on this or a fresh machine (optimizer, normalizers, RNG and env state);
a checkpoint that cannot be restored whole (a file damaged or without its recorded sha256, an
optimizer state that is more than tensors) stops the run with one line naming the file, exit 2.
A config with ``stages`` (``training.config.TrainStage``) runs its whole stage schedule in one run;
a resume recomputes the stage in force from the saved env steps.
"""

from __future__ import annotations

import argparse
import json

from tog_policy.checkpoint import refuse_bad_checkpoint
from training.config import load_train_config
from training.ppo import Trainer


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Recurrent PPO training for tog")
    parser.add_argument("--config", required=True, help="training YAML (training/configs/*.yaml)")
    parser.add_argument("--run-dir", required=True, help="directory for logs and checkpoints")
    parser.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --run-dir")
    parser.add_argument("--max-iterations", type=int, default=None, help="stop after this many iterations")
    args = parser.parse_args(argv)
    with refuse_bad_checkpoint("train"):  # --resume, init_from: a checkpoint loads whole or the run stops
        trainer = Trainer(load_train_config(args.config), args.run_dir)
        rows = trainer.train(resume=args.resume, max_iterations=args.max_iterations)
    last = {k: (None if isinstance(v, float) and v != v else v) for k, v in (rows[-1] if rows else {}).items()}
    print(json.dumps({"iteration": trainer.iteration, "env_steps": trainer.env_steps,
                      "wall_time_s": round(trainer.wall_time_s, 1),
                      "success_rate": last.get("success_rate"), "episode_return": last.get("episode_return"),
                      "checkpoint": str(trainer.checkpoint_dirs()[-1]) if trainer.checkpoint_dirs() else None}))


if __name__ == "__main__":
    main()
