"""Synergy model metrics: reconstruction RMSE and the latent smoothness of Dimou et al. (ICRA 2021)."""

from __future__ import annotations

import numpy as np

from tog_sim.constants import FINGER_JOINT_NAMES

from .models import SynergyModel


def reconstruction_rmse(model: SynergyModel, postures: np.ndarray, condition=None) -> dict:
    """RMSE (rad) of decode(encode(q)) against q, per joint and overall."""
    q = np.asarray(postures, dtype=np.float64)
    recon = model.decode_numpy(model.encode(q, condition), condition).astype(np.float64)
    err = recon - q
    per_joint = np.sqrt((err**2).mean(axis=0))
    return {"overall_rad": round(float(np.sqrt((err**2).mean())), 6),
            "per_joint_rad": {name: round(float(v), 6) for name, v in zip(FINGER_JOINT_NAMES, per_joint)}}


def latent_grid(model: SynergyModel, points_per_axis: int) -> np.ndarray:
    """Regular grid (points_per_axis ** latent_dim, latent_dim) over the model's latent bounds."""
    axes = [np.linspace(lo, hi, points_per_axis) for lo, hi in zip(model.latent_low, model.latent_high)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, model.latent_dim)


def latent_smoothness(model: SynergyModel, points_per_axis: int = 10, condition=None) -> dict:
    """Mean distance (rad, L2 over the 16 joints) between decoded postures of neighbouring grid points.

    The grid spans the model's latent bounds with ``points_per_axis`` points per axis, so every
    model is probed with the same number of steps across its usable latent range; neighbours
    are the grid points one step apart along any axis. Lower is smoother. The largest
    neighbour distance is reported too (a jump in the decoded posture).
    """
    k = model.latent_dim
    grid = latent_grid(model, points_per_axis)
    cond = None if condition is None else [condition] * len(grid)
    postures = model.decode_numpy(grid, cond).astype(np.float64).reshape((points_per_axis,) * k + (-1,))
    dists = []
    for axis in range(k):
        diff = np.diff(postures, axis=axis)
        dists.append(np.linalg.norm(diff, axis=-1).ravel())
    d = np.concatenate(dists)
    return {"mean_neighbour_distance_rad": round(float(d.mean()), 6), "max_neighbour_distance_rad": round(float(d.max()), 6),
            "points_per_axis": points_per_axis}
