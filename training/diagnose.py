"""Per-cell trace of a checkpoint: where each object x intent cell's episodes go wrong.

    python -m training.diagnose --checkpoint runs/experiments/ppo_vae_d2_stage4/best --episodes 60
    python -m training.diagnose --checkpoint DIR --pregrasp --stochastic   # from the curriculum's starts, sampled

Runs ``--episodes`` episodes (cells assigned as in ``make eval``, validation-free diagnostic seeds)
in the checkpoint's own training env (its randomization), from the nominal start unless
``--pregrasp`` (every episode from the start-state curriculum's pre-grasp pose, with the
checkpoint's curriculum settings), actions deterministic unless ``--stochastic`` (the policy's
sampled actions, as in training). Per cell it prints: success, the grasp point's closest and final
distance to the commanded target, the share of steps touching / grasping / pressing the object,
with the hand or the object on the table, the mean maximum lift, the first grasp step, and the
mean action over the first 40 steps and after. One JSON object last (cell -> figures).

This is the instrument that told "never touches the flashlight" from "touches but cannot hold it"
(docs/decisions.md); ``metrics.csv`` only has the shares over all cells.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

DIAGNOSTIC_SEED_BASE = 7_000_000
"""Diagnostic episodes' seeds start here: apart from training, validation and evaluation seeds."""


def diagnose(checkpoint: str | Path, episodes: int, pregrasp: bool = False, stochastic: bool = False,
             seed: int = 0) -> dict[str, dict]:
    """Run the episodes; {"object/intent": figures} (see the module docstring)."""
    import torch

    from tog_policy.policy import Policy
    from training.config import checkpoint_train_config
    from training.envs import env_fingerprint, intent_names, make_env, nominal_start, object_names
    from training.evaluate import trial_cells

    torch.set_num_threads(1)
    checkpoint = Path(checkpoint)
    cfg = checkpoint_train_config(checkpoint)  # the stage in force when it was saved
    env_overrides = dict(nominal_start(cfg.env_kind, cfg.env))
    if pregrasp:
        curriculum = dict(cfg.env.get("start_curriculum", {}))
        if not curriculum:
            raise ValueError(f"{checkpoint} was trained without a start-state curriculum: --pregrasp has no pose to use")
        curriculum.update(pregrasp_fraction=1.0, anneal_env_steps=0, anneal_start_env_steps=0, object_scale={},
                          cell_scale={})
        env_overrides["start_curriculum"] = curriculum
    env, env_cfg, decoder = make_env(cfg.env_kind, env_overrides, episodes, 1, cfg.synergy_path)
    fingerprint = env_fingerprint(env, env_cfg, decoder)
    fingerprint["env_kind"] = cfg.env_kind
    policy = Policy.load(checkpoint, batch_size=episodes, expected_fingerprint=fingerprint)
    objects, intents = object_names(env), intent_names(env)
    obj_idx, intent_idx = trial_cells(episodes, len(objects), len(intents))
    obs = env.reset(DIAGNOSTIC_SEED_BASE + seed * episodes + np.arange(episodes),
                    objects=[objects[i] for i in obj_idx], intents=[intents[i] for i in intent_idx])
    policy.reset()
    keys = ("touching", "grasping", "pressing", "hand_on_table", "object_on_table")
    trace: dict[str, list] = {k: [] for k in keys + ("lift_height_m", "dist", "action")}
    success = np.zeros(episodes, dtype=bool)
    ended = np.zeros(episodes, dtype=bool)
    rows = np.arange(episodes)
    while not ended.all():
        action = policy.act(obs, deterministic=not stochastic)
        obs, _, _, done, info = env.step(action)
        live = ~ended
        for k in keys:
            trace[k].append(np.where(live, np.asarray(info[k], dtype=float), np.nan))
        trace["lift_height_m"].append(np.where(live, info["lift_height_m"], np.nan))
        trace["dist"].append(np.where(live, info["dist_to_targets"][rows, intent_idx], np.nan))
        trace["action"].append(np.where(live[:, None], np.asarray(action, dtype=float), np.nan))
        success |= np.asarray(info["success"], dtype=bool) & live
        ended |= np.asarray(done, dtype=bool)
    arrays = {k: np.asarray(v) for k, v in trace.items()}  # (steps, episodes[, action_dim])
    report: dict[str, dict] = {}
    for o, obj in enumerate(objects):
        for i, intent in enumerate(intents):
            sel = (obj_idx == o) & (intent_idx == i)
            if not sel.any():
                continue
            grasp = arrays["grasping"][:, sel]
            first = [int(np.argmax(g == 1.0)) if np.any(g == 1.0) else None for g in grasp.T]
            firsts = [f for f in first if f is not None]
            act = arrays["action"][:, sel]
            report[f"{obj}/{intent}"] = {
                "episodes": int(sel.sum()),
                "success": float(success[sel].mean()),
                "closest_distance_m": float(np.nanmin(arrays["dist"][:, sel], axis=0).mean()),
                "final_distance_m": float(np.nanmean([d[~np.isnan(d)][-1] for d in arrays["dist"][:, sel].T])),
                **{f"share_{k}": float(np.nanmean(arrays[k][:, sel])) for k in keys},
                "max_lift_m": float(np.nanmax(arrays["lift_height_m"][:, sel], axis=0).mean()),
                "episodes_grasped": len(firsts),
                "first_grasp_step": float(np.mean(firsts)) if firsts else None,
                "mean_action_first_40": np.round(np.nanmean(act[:40], axis=(0, 1)), 3).tolist(),
                "mean_action_after_40": np.round(np.nanmean(act[40:], axis=(0, 1)), 3).tolist(),
            }
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="a checkpoint directory (meta.json, configs/train.yaml)")
    parser.add_argument("--episodes", type=int, default=60, help="episodes, spread over the cells (default 60)")
    parser.add_argument("--pregrasp", action="store_true", help="start every episode at the curriculum's pre-grasp pose")
    parser.add_argument("--stochastic", action="store_true", help="sample actions (as in training), not the mean")
    parser.add_argument("--seed", type=int, default=0, help="picks the diagnostic seeds (default 0)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if not (Path(args.checkpoint) / "configs" / "train.yaml").is_file():
        parser.error(f"{args.checkpoint} is not a checkpoint directory (no configs/train.yaml): pass a run's "
                     "best/ or checkpoints/iter_NNNNNN/")
    try:
        report = diagnose(args.checkpoint, args.episodes, args.pregrasp, args.stochastic, args.seed)
    except ValueError as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from exc
    print(f"{'cell':<20} {'succ':>5} {'closest':>8} {'final':>6} {'touch':>6} {'grasp':>6} {'press':>6} "
          f"{'hand/tbl':>8} {'obj/tbl':>7} {'lift':>6} {'grasped':>7}")
    for cell, r in report.items():
        print(f"{cell:<20} {r['success']:5.2f} {r['closest_distance_m'] * 100:6.1f}cm {r['final_distance_m'] * 100:4.1f}cm "
              f"{r['share_touching']:6.2f} {r['share_grasping']:6.2f} {r['share_pressing']:6.2f} "
              f"{r['share_hand_on_table']:8.2f} {r['share_object_on_table']:7.2f} {r['max_lift_m'] * 100:4.1f}cm "
              f"{r['episodes_grasped']:>3}/{r['episodes']:<3}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
