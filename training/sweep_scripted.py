"""Sweep the scripted grasp's per-part offsets in a training env; prints the best per cell as JSON.

    python -m training.sweep_scripted [--config training/configs/imitation.yaml] [--cells light_bulb/handoff]
        [--along -0.02 0 0.02] [--across ...] [--height ...] [--seeds 4] [--refine-below 0.75]
    python -m training.sweep_scripted --config training/configs/experiments/joint_s0.yaml --check 40
    python -m training.sweep_scripted --config training/configs/experiments/ppo_pca_d2.yaml \
        --cells light_bulb/handoff --human-closures 8 --seeds 10

``tog_sim.scripted.PART_GRASPS`` is tuned for the placeholder targets; a training config with
other targets (the synergy pipeline's k-means targets) sets ``demos.scripted_offsets`` from this
sweep. Score of an offset: the fraction of seeds (with the env's spawn noise) that lift and end
closer to the commanded intent's target; the choice maximizes score + 0.5 x the mean score of its
along/across neighbours, so a lucky isolated point loses to a robust one. ``--refine-below S``
re-sweeps the cells scoring below S on a wide grid (how the shipped light_bulb/handoff offset was
found; every experiment arm's offsets come from this procedure in its own action space).
``--check N`` runs the config's own offsets on N fresh seeds per cell instead of sweeping.
``--human-closures N`` keeps the config's offsets and closes the hand on up to N box points nearest
the cell's retargeted (synthetic) human postures instead: whether the synergy's box can hold the
grasp humans make on that part at all.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys

import numpy as np

WIDE_ALONG_ACROSS = [-0.03, -0.02, -0.01, 0.0, 0.01, 0.02, 0.03]
WIDE_HEIGHT = [-0.025, -0.02, -0.012, -0.004]
SWEEP_FIRST_SEED = 900_000
CHECK_FIRST_SEED = 950_000  # fresh seeds for --check, apart from the sweep's


def _scripted_task_success(env_kind: str, env_overrides: dict, cells: list[tuple[str, str]], first_seed: int,
                           threads: int, synergy_path: str | None, **grasp) -> np.ndarray:
    """One episode of the scripted grasp per entry of ``cells`` (object, intent), seeds from
    ``first_seed``; ``grasp``: ScriptedGrasp's ``grasps=`` or ``part_grasps=``. Per episode: lifted
    and closer to the commanded intent's target (task success)."""
    from tog_sim.constants import INTENTS
    from tog_sim.robot import intent_correct
    from tog_sim.scripted import ScriptedGrasp
    from training.envs import make_env

    env, cfg, _ = make_env(env_kind, env_overrides, len(cells), threads, synergy_path)
    try:
        env.auto_reset = False
        obs = env.reset(np.arange(len(cells)) + first_seed, objects=[c[0] for c in cells],
                        intents=[c[1] for c in cells])
        policy = ScriptedGrasp(env, **grasp)
        for _ in range(cfg.episode_steps):
            obs, _, _, _, info = env.step(policy.act(obs))
    finally:
        env.close()
    intent = np.array([INTENTS.index(c[1]) for c in cells])
    return np.asarray(info["success"], bool) & intent_correct(info["dist_to_targets"], intent)


def sweep(env_kind: str, env_overrides: dict, cells: list[tuple[str, str]], along: list[float],
          across: list[float], height: list[float], seeds: int, threads: int = 2,
          synergy_path: str | None = None) -> dict:
    from dataclasses import replace

    from tog_sim.scripted import PART_GRASPS

    offsets = list(itertools.product(along, across, height))
    rows = [(c, k, s) for c in cells for k in range(len(offsets)) for s in range(seeds)]
    grasps = [replace(PART_GRASPS[c], offset_along_fingers_m=offsets[k][0], offset_across_m=offsets[k][1],
                      height_offset_m=offsets[k][2]) for c, k, _ in rows]
    ok = _scripted_task_success(env_kind, env_overrides, [c for c, _, _ in rows], SWEEP_FIRST_SEED, threads,
                                synergy_path, grasps=grasps)
    score = ok.reshape(len(cells), len(along), len(across), len(height), seeds).mean(-1)
    out = {}
    for ci, cell in enumerate(cells):
        g = score[ci]
        pad = np.pad(g, ((1, 1), (1, 1), (0, 0)), mode="edge")
        smooth = sum(pad[1 + a:1 + a + len(along), 1 + b:1 + b + len(across)]
                     for a in (-1, 0, 1) for b in (-1, 0, 1)) / 9
        k = np.unravel_index(np.argmax(g + 0.5 * smooth), g.shape)
        out["/".join(cell)] = {"offsets": [along[k[0]], across[k[1]], height[k[2]]],
                               "task_success": float(g[k]), "neighbourhood": float(smooth[k])}
    return out


def main(argv: list[str] | None = None) -> None:
    from tog_sim.constants import INTENTS
    from tog_sim.objects import OBJECT_NAMES
    from training.config import load_train_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="training/configs/imitation.yaml")
    parser.add_argument("--cells", nargs="*", default=[f"{o}/{i}" for o in OBJECT_NAMES for i in INTENTS])
    parser.add_argument("--along", nargs="*", type=float, default=[-0.02, -0.01, 0.0, 0.01, 0.02])
    parser.add_argument("--across", nargs="*", type=float, default=[-0.02, -0.01, 0.0, 0.01, 0.02])
    parser.add_argument("--height", nargs="*", type=float, default=[-0.02, -0.012, -0.004])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--refine-below", type=float, default=None, metavar="SCORE",
                        help="re-sweep the cells whose best score is below SCORE on the wide grid "
                             f"(along/across {WIDE_ALONG_ACROSS}, height {WIDE_HEIGHT}); keep the better")
    parser.add_argument("--check", type=int, default=0, metavar="N",
                        help="instead of sweeping: run the config's own offsets on N fresh seeds per cell")
    parser.add_argument("--human-closures", type=int, default=0, metavar="N",
                        help="instead of sweeping: close the hand on the box points nearest the cell's human "
                             "postures, N candidates per cell, --seeds each (synergy modes, latent dim <= 2)")
    args = parser.parse_args(argv)
    cfg = load_train_config(args.config)
    cells = [tuple(c.split("/")) for c in args.cells]
    if args.human_closures:
        print(json.dumps(human_closures(cfg, cells, args.human_closures, args.seeds)))
        return
    if args.check:
        print(json.dumps(check(cfg, cells, args.check)))
        return
    out = sweep(cfg.env_kind, cfg.env, cells, args.along, args.across, args.height, args.seeds,
                synergy_path=cfg.synergy_path)
    if args.refine_below is not None:
        weak = [c for c in cells if out["/".join(c)]["task_success"] < args.refine_below]
        if weak:
            wide = sweep(cfg.env_kind, cfg.env, weak, WIDE_ALONG_ACROSS, WIDE_ALONG_ACROSS, WIDE_HEIGHT, args.seeds,
                         synergy_path=cfg.synergy_path)
            for cell, row in wide.items():
                row["grid"] = "wide"
                if (row["task_success"], row["neighbourhood"]) > (out[cell]["task_success"], out[cell]["neighbourhood"]):
                    out[cell] = row
    print(json.dumps(out))
    print("scripted_offsets:  # python -m training.sweep_scripted " + " ".join(sys.argv[1:] if argv is None else argv), file=sys.stderr)
    for cell, row in out.items():
        print(f"    {cell}: {row['offsets']}   # {row['task_success']:.2f}, neighbourhood {row['neighbourhood']:.2f}"
              + (" (wide grid)" if row.get("grid") == "wide" else ""), file=sys.stderr)


def human_closures(cfg, cells: list[tuple[str, str]], candidates: int, seeds: int, threads: int = 2,
                   points_per_axis: int = 121) -> dict:
    """The scripted grasp (the config's offsets and approach) closing the hand on the box points
    nearest the cell's retargeted human postures, instead of the point nearest the hand-tuned
    joint-mode posture: can the synergy's box hold the grasp humans make on this part?

    Per cell: each human posture's nearest point of a ``points_per_axis`` grid over the action box
    (synergy modes, latent dim <= 2), deduplicated; up to ``candidates`` of them, evenly spread in
    the order of their RMSE to the human posture (closest first); each run on ``seeds`` seeds
    (``CHECK_FIRST_SEED`` on). Returns per cell each candidate's latent, its RMSE (rad, over the
    16 joints) to its human posture, and its task success, plus the best."""
    from tog_synergy.artifacts import default_postures_path
    from tog_synergy.postures import load_retargeted_postures
    from training.envs import make_env

    probe, _, _ = make_env(cfg.env_kind, cfg.env, 1, 1, cfg.synergy_path)
    try:
        dim = probe.action_dim - 6
        if probe.config.hand_action_mode == "joint" or dim > 2:
            raise SystemExit("--human-closures needs a synergy mode of latent dim 1 or 2")
        axis = np.linspace(-1.0, 1.0, points_per_axis)
        grid = np.stack(np.meshgrid(*([axis] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
        box = probe.hand_targets(grid)
    finally:
        probe.close()
    human = load_retargeted_postures(default_postures_path())
    out = {}
    for cell in cells:
        postures = human[cell]
        rmse = np.sqrt(((postures[:, None, :] - box[None]) ** 2).mean(axis=2))  # (humans, grid)
        nearest = rmse.argmin(axis=1)
        picks: dict[int, float] = {}
        for h in np.argsort(rmse[np.arange(len(postures)), nearest]):
            picks.setdefault(int(nearest[h]), float(rmse[h, nearest[h]]))
        order = list(picks)
        chosen = [order[k] for k in np.unique(np.linspace(0, len(order) - 1, min(candidates, len(order))).round().astype(int))]
        envs = [c for c in chosen for _ in range(seeds)]
        ok = _scripted_task_success(cfg.env_kind, cfg.env, [cell] * len(envs), CHECK_FIRST_SEED, threads,
                                    cfg.synergy_path, part_grasps=cfg.demos.part_grasps(),
                                    close_latents=grid[envs]).reshape(len(chosen), seeds).mean(axis=1)
        rows = [{"latent": [round(float(v), 4) for v in grid[c]], "rmse_to_human_rad": round(picks[c], 4),
                 "task_success": float(v)} for c, v in zip(chosen, ok)]
        out["/".join(cell)] = {"human_postures": len(postures), "distinct_nearest_points": len(order),
                               "seeds": seeds, "candidates": rows,
                               "best_task_success": max(r["task_success"] for r in rows)}
    return out


def check(cfg, cells: list[tuple[str, str]], n: int, threads: int = 2) -> dict:
    """The scripted grasp with the config's ``demos`` offsets on ``n`` fresh seeds per cell
    (``CHECK_FIRST_SEED`` on): task success per cell and overall."""
    ok = _scripted_task_success(cfg.env_kind, cfg.env, [c for c in cells for _ in range(n)], CHECK_FIRST_SEED,
                                threads, cfg.synergy_path, part_grasps=cfg.demos.part_grasps())
    per_cell = ok.reshape(len(cells), n).mean(1)
    return {"task_success": float(ok.mean()), "seeds_per_cell": n,
            "cells": {"/".join(c): float(v) for c, v in zip(cells, per_cell)}}


if __name__ == "__main__":
    main()
