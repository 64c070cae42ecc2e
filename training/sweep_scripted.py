"""Sweep the scripted grasp's per-part offsets in a training env; prints the best per cell as JSON.

    python -m training.sweep_scripted [--config training/configs/default.yaml] [--cells light_bulb/handoff]
        [--along -0.02 0 0.02] [--across ...] [--height ...] [--seeds 4] [--refine-below 0.75]
    python -m training.sweep_scripted --config training/configs/experiments/joint_s0.yaml --check 40

``tog_sim.scripted.PART_GRASPS`` is tuned for the placeholder targets; a training config with
other targets (the synergy pipeline's k-means targets) sets ``demos.scripted_offsets`` from this
sweep. Score of an offset: the fraction of seeds (with the env's spawn noise) that lift and end
closer to the commanded intent's target; the choice maximizes score + 0.5 x the mean score of its
along/across neighbours, so a lucky isolated point loses to a robust one. ``--refine-below S``
re-sweeps the cells scoring below S on a wide grid (how the shipped light_bulb/handoff offset was
found; every experiment arm's offsets come from this procedure in its own action space).
``--check N`` runs the config's own offsets on N fresh seeds per cell instead of sweeping.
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
    parser.add_argument("--config", default="training/configs/default.yaml")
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
    args = parser.parse_args(argv)
    cfg = load_train_config(args.config)
    cells = [tuple(c.split("/")) for c in args.cells]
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
