"""How a synergy's latent box looks to the policy that acts in it: the geometry of closing the hand.

The env maps a policy action a in [-1, 1]^d linearly onto the synergy's latent box
(``latent_low``..``latent_high``) and decodes it into 16 finger targets. To grasp, a policy must
find the actions that close thumb and fingers together around the object; a Gaussian policy does
so by moving its mean along the gradient of return, so what matters is whether "close the hand
more" is one direction everywhere in the box (a linear synergy: PCA) or turns from place to place
(a curved one: the VAE decoder). Every figure is in action units, so synergies with boxes of any
size compare directly:

- ``closure_gradient_consistency``: the share of the box where the gradient of the mean flexion
  (15 flexion joints, each scaled to its limits: 0 open, 1 at its closing limit) points within 45
  degrees of its direction at the box centre; 1.0 for any linear synergy (None when the centre's
  gradient is zero);
- ``closure_gradient_coherence``: the length of the mean of the unit gradients over the box, the
  same question without a reference point: 1.0 when they all point one way, near 0 when they
  spread over every direction;
- ``closure_gradient_reversed``: the share where it points more than 90 degrees away (pushing the
  action the way that closes the hand at the centre opens it there);
- ``closure_gradient_norm_median``: how much mean flexion one unit of action buys;
- ``posture_rad_per_action_median``: finger motion (L2 over the 16 joints, rad) per unit action,
  per latent axis: what the policy's exploration noise does to the fingers;
- ``thumb_finger_flexion_corr``: correlation over the box of the thumb's and the four fingers' mean
  flexion (a grasp needs both);
- ``flexion_range``: the least and most closed decoded hand in the box;
- ``share_near_human_{0.10,0.15,0.25}_rad_rmse``: the share of the box whose decoded posture is
  within that RMSE of a retargeted human posture (when postures are given);
- ``human_posture_reach`` (the CLI's second table): per object and intent, how close the box comes
  to each retargeted human posture of that cell (median and 90th percentile RMSE).

    python -m tog_synergy.action_geometry            # every committed artifact, as a table and JSON
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from tog_sim.constants import FINGER_JOINT_NAMES
from tog_sim.decoders import FINGER_LOWER_RAD as LOWER_RAD
from tog_sim.decoders import FINGER_UPPER_RAD as UPPER_RAD
from tog_sim.decoders import finger_targets_from_latent

from .postures import nearest_posture_distance

FLEXION = np.array([not n.endswith("_abduction") for n in FINGER_JOINT_NAMES])
THUMB = np.array([n.startswith("rh8d_thumb") for n in FINGER_JOINT_NAMES])
NEAR_HUMAN_RMSE_RAD = (0.10, 0.15, 0.25)


def action_grid(latent_dim: int, points_per_axis: int) -> np.ndarray:
    """Regular grid over [-1, 1]^latent_dim, (points_per_axis ** latent_dim, latent_dim), 'ij' order."""
    axes = [np.linspace(-1.0, 1.0, points_per_axis)] * latent_dim
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, latent_dim)


def decode_actions(model, actions: np.ndarray) -> np.ndarray:
    """Finger targets (N, 16) rad of actions in [-1, 1]^d: the env's linear map onto the latent box,
    then the env's and the decoder node's own decode step (``finger_targets_from_latent``)."""
    low, high = np.asarray(model.latent_low, float), np.asarray(model.latent_high, float)
    z = low + (np.asarray(actions, float) + 1.0) * 0.5 * (high - low)
    return finger_targets_from_latent(model, z)


def action_space_geometry(model, points_per_axis: int | None = None, human_postures: np.ndarray | None = None) -> dict:
    """The figures of the module docstring for ``model`` (latent_dim, latent_low/high, decode_numpy)."""
    k = int(model.latent_dim)
    n = points_per_axis or {1: 201, 2: 81, 3: 25}.get(k, 9)
    if n < 3:
        raise ValueError(f"points_per_axis must be >= 3 to take a centred gradient, got {n}")
    axis = np.linspace(-1.0, 1.0, n)
    q = decode_actions(model, action_grid(k, n))
    unit = (q - LOWER_RAD) / (UPPER_RAD - LOWER_RAD)
    closure = unit[:, FLEXION].mean(1)
    shape = (n,) * k
    grads = np.gradient(closure.reshape(shape), *([axis] * k))
    grads = [grads] if k == 1 else grads
    g = np.stack([gi.ravel() for gi in grads], 1)
    centre = np.ravel_multi_index((n // 2,) * k, shape)
    g0 = g[centre]
    norms = np.linalg.norm(g, axis=1)
    flat_centre = np.linalg.norm(g0) < 1e-9  # no closing direction at the centre to compare with
    cos = (g @ g0) / np.maximum(norms * np.linalg.norm(g0), 1e-12)
    step = axis[1] - axis[0]
    q_grid = q.reshape(shape + (16,))
    motion = [float(np.median(np.linalg.norm(np.diff(q_grid, axis=a), axis=-1)) / step) for a in range(k)]
    thumb = unit[:, THUMB & FLEXION].mean(1)
    fingers = unit[:, ~THUMB].mean(1)
    out = {
        "latent_dim": k,
        "points_per_axis": n,
        "closure_gradient_consistency": None if flat_centre else round(float((cos > np.cos(np.pi / 4)).mean()), 4),
        "closure_gradient_coherence": round(float(np.linalg.norm(
            (g[norms > 1e-9] / norms[norms > 1e-9, None]).mean(0))), 4) if (norms > 1e-9).any() else None,
        "closure_gradient_reversed": None if flat_centre else round(float((cos < 0).mean()), 4),
        "closure_gradient_norm_median": round(float(np.median(norms)), 4),
        "closure_gradient_at_centre": [round(float(v), 4) for v in g0],
        "posture_rad_per_action_median": [round(m, 4) for m in motion],
        "thumb_finger_flexion_corr": round(float(np.corrcoef(thumb, fingers)[0, 1]), 4)
        if thumb.std() > 0 and fingers.std() > 0 else None,
        "flexion_range": [round(float(closure.min()), 4), round(float(closure.max()), 4)],
    }
    if human_postures is not None:
        rmse = nearest_posture_distance(q, human_postures) / np.sqrt(16)
        for r in NEAR_HUMAN_RMSE_RAD:
            out[f"share_near_human_{r:.2f}_rad_rmse"] = round(float((rmse < r).mean()), 4)
    return out


def human_posture_reach(model, postures: dict[tuple[str, str], np.ndarray],
                        points_per_axis: int | None = None) -> dict[str, dict[str, float]]:
    """The other way round from ``share_near_human``: per (object, intent) cell of retargeted
    human postures, how close the box comes to them: the RMSE (rad, over the 16 joints) from each
    posture to the nearest decoded posture of the action grid, as its median and 90th percentile.
    A cell whose grasps the synergy cannot shape stands out by a larger reach than the others'."""
    k = int(model.latent_dim)
    n = points_per_axis or {1: 401, 2: 121, 3: 31}.get(k, 11)
    q = decode_actions(model, action_grid(k, n))
    out = {}
    for (obj, intent), human in sorted(postures.items()):
        rmse = nearest_posture_distance(np.asarray(human, float), q) / np.sqrt(16)
        out[f"{obj}/{intent}"] = {"median": round(float(np.median(rmse)), 4),
                                  "p90": round(float(np.percentile(rmse, 90)), 4)}
    return out


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def main(argv: list[str] | None = None) -> None:
    from .artifacts import default_path, default_postures_path
    from .models import load_synergy
    from .postures import load_retargeted_postures

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--kinds", nargs="*", default=["pca", "vae"], choices=["pca", "vae"])
    parser.add_argument("--dims", nargs="*", type=int, default=[1, 2, 3, 4, 5])
    parser.add_argument("--points-per-axis", type=int, default=None, help="grid points per latent axis "
                        "(default: 201, 81, 25, 9, 9 for latent dims 1 to 5; the reach table's "
                        "finer 401, 121, 31, 11, 11)")
    args = parser.parse_args(argv)
    by_cell = load_retargeted_postures(default_postures_path())
    human = np.concatenate(list(by_cell.values()))
    rows, reach = {}, {}
    for kind in args.kinds:
        for d in args.dims:
            path = default_path(kind, d)
            if not path.is_file():
                print(f"{path.name}: no such artifact; run `make synergy`", file=sys.stderr)
                continue
            model = load_synergy(path)
            rows[f"{kind}_d{d}"] = action_space_geometry(model, args.points_per_axis, human)
            reach[f"{kind}_d{d}"] = human_posture_reach(model, by_cell, args.points_per_axis)
    print("| synergy | closure gradient within 45 deg of the centre's | coherence | reversed | mean flexion per unit action "
          "| finger motion per unit action, per axis (rad) | thumb-finger flexion corr | flexion range "
          "| box within 0.15 rad RMSE of a human posture |")
    print("|" + "---|" * 9)
    for name, r in rows.items():
        print(f"| {name} | {_fmt(r['closure_gradient_consistency'])} | {_fmt(r['closure_gradient_coherence'])} | {_fmt(r['closure_gradient_reversed'])} | "
              f"{r['closure_gradient_norm_median']:.2f} | "
              + ", ".join(f"{m:.2f}" for m in r["posture_rad_per_action_median"])
              + f" | {_fmt(r['thumb_finger_flexion_corr'])} | {r['flexion_range'][0]:.2f}-{r['flexion_range'][1]:.2f} | "
              f"{r['share_near_human_0.15_rad_rmse']:.2f} |")
    cells = list(next(iter(reach.values()))) if reach else []
    print()
    print("| synergy | " + " | ".join(cells) + " |  (RMSE, rad, from each human posture of the cell to the box: median / p90)")
    print("|" + "---|" * (len(cells) + 1))
    for name, r in reach.items():
        print(f"| {name} | " + " | ".join(f"{r[c]['median']:.3f} / {r[c]['p90']:.3f}" for c in cells) + " |")
    for name in rows:
        rows[name]["human_posture_reach"] = reach[name]
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
