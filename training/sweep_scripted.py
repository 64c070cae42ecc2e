"""Sweep the scripted grasp's per-part offsets in a training env; prints the best per cell as JSON.

    python -m training.sweep_scripted [--config training/configs/default.yaml] [--cells light_bulb/handoff]
        [--along -0.02 0 0.02] [--across ...] [--height ...] [--seeds 4]

``tog_sim.scripted.PART_GRASPS`` is tuned for the placeholder targets; a training config with
other targets (the synergy pipeline's k-means targets) sets ``demos.scripted_offsets`` from this
sweep. Score of an offset: the fraction of seeds (with the env's spawn noise) that lift and end
closer to the commanded intent's target; the choice maximizes score + 0.5 x the mean score of its
along/across neighbours, so a lucky isolated point loses to a robust one.
"""

from __future__ import annotations

import argparse
import itertools
import json

import numpy as np


def sweep(env_kind: str, env_overrides: dict, cells: list[tuple[str, str]], along: list[float],
          across: list[float], height: list[float], seeds: int, threads: int = 2) -> dict:
    from dataclasses import replace

    from tog_sim.constants import INTENTS
    from tog_sim.scripted import PART_GRASPS, ScriptedGrasp
    from training.envs import make_env

    offsets = list(itertools.product(along, across, height))
    rows = [(c, k, s) for c in cells for k in range(len(offsets)) for s in range(seeds)]
    env, cfg, _ = make_env(env_kind, env_overrides, len(rows), threads)
    env.auto_reset = False
    obs = env.reset(np.arange(len(rows)) + 900_000, objects=[r[0][0] for r in rows],
                    intents=[r[0][1] for r in rows])
    grasps = [replace(PART_GRASPS[c], offset_along_fingers_m=offsets[k][0], offset_across_m=offsets[k][1],
                      height_offset_m=offsets[k][2]) for c, k, _ in rows]
    policy = ScriptedGrasp(env, grasps=grasps)
    for _ in range(cfg.episode_steps):
        obs, _, _, _, info = env.step(policy.act(obs))
    env.close()
    intent = np.array([INTENTS.index(c[1]) for c, _, _ in rows])
    dist = info["dist_to_targets"]
    correct = dist[np.arange(len(rows)), intent] < dist[np.arange(len(rows)), 1 - intent]
    score = (info["success"] & correct).reshape(len(cells), len(along), len(across), len(height), seeds).mean(-1)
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
    from training.ppo import load_train_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="training/configs/default.yaml")
    parser.add_argument("--cells", nargs="*", default=[f"{o}/{i}" for o in OBJECT_NAMES for i in INTENTS])
    parser.add_argument("--along", nargs="*", type=float, default=[-0.02, -0.01, 0.0, 0.01, 0.02])
    parser.add_argument("--across", nargs="*", type=float, default=[-0.02, -0.01, 0.0, 0.01, 0.02])
    parser.add_argument("--height", nargs="*", type=float, default=[-0.02, -0.012, -0.004])
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args(argv)
    cfg = load_train_config(args.config)
    cells = [tuple(c.split("/")) for c in args.cells]
    print(json.dumps(sweep(cfg.env_kind, cfg.env, cells, args.along, args.across, args.height, args.seeds)))


if __name__ == "__main__":
    main()
