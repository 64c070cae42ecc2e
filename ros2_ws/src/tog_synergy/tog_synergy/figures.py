"""Report figures: decoded postures over a 2-D latent grid, grasp points and targets per object."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tog_sim.objects import OBJECTS, quat_to_matrix

from .hand_model import NOMINAL_HAND_LENGTH_M, HandShape, hand_keypoints, thumb_chain
from .keypoints import FINGER_KEYPOINTS
from .models import SynergyModel
from .retarget import HUMAN_RANGES_RAD, _unsigned_angle, joint_limits

_HUMAN = np.array(list(HUMAN_RANGES_RAD.values()))


def robot_to_human_angles(q: np.ndarray) -> np.ndarray:
    """Invert the linear remap: RH8D joints (16,) -> the human angles (16,) of retarget.py."""
    low, high = joint_limits()
    frac = (np.asarray(q) - low) / (high - low)
    return _HUMAN[:, 0] + frac * (_HUMAN[:, 1] - _HUMAN[:, 0])


def posture_keypoints(q: np.ndarray, shape: HandShape | None = None) -> np.ndarray:
    """Keypoints (21, 3) of the human hand model in the posture an RH8D posture was retargeted from.

    Thumb: palmar abduction from T0, CMC flexion solved so the keypoint-1 angle matches T1.
    Fingers: MCP, PIP, DIP flexion; no abduction; palm arch 0.3.
    """
    shape = shape or HandShape(NOMINAL_HAND_LENGTH_M)
    h = robot_to_human_angles(q)
    cmc_grid = np.linspace(-0.3, 1.2, 151)
    cand = np.stack([np.full_like(cmc_grid, h[0]), cmc_grid, np.zeros_like(cmc_grid), np.zeros_like(cmc_grid)], -1)
    joints = thumb_chain(shape, cand)[0]
    angle = _unsigned_angle(joints[:, 0] - 0.0, joints[:, 1] - joints[:, 0])
    cmc = cmc_grid[int(np.argmin(np.abs(angle - h[1])))]
    fingers = {f: h[4 + 3 * i: 7 + 3 * i] for i, f in enumerate(("index", "middle", "ring", "little"))}
    return hand_keypoints(shape, np.array([h[0], cmc, h[2], h[3]]), fingers, dict.fromkeys(fingers, 0.0), 0.3)


def _project(points: np.ndarray) -> np.ndarray:
    az, el = np.deg2rad(35.0), np.deg2rad(25.0)
    rot_y = np.array([[np.cos(az), 0, np.sin(az)], [0, 1, 0], [-np.sin(az), 0, np.cos(az)]])
    rot_x = np.array([[1, 0, 0], [0, np.cos(el), -np.sin(el)], [0, np.sin(el), np.cos(el)]])
    p = points @ (rot_x @ rot_y).T
    return p[:, :2]


def draw_hand(ax, keypoints: np.ndarray) -> None:
    """Stick figure of 21 keypoints (projected obliquely) on a matplotlib axis."""
    p = _project(keypoints)
    colors = {"thumb": "tab:red", "index": "tab:orange", "middle": "tab:green", "ring": "tab:blue", "little": "tab:purple"}
    for finger, chain in FINGER_KEYPOINTS.items():
        idx = [0, *chain]
        ax.plot(p[idx, 0], p[idx, 1], "-o", color=colors[finger], lw=1.5, ms=1.5)
    ax.set_xlim(-0.13, 0.13)
    ax.set_ylim(-0.03, 0.23)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def latent_grid_figure(model: SynergyModel, path: str | Path, title: str, points_per_axis: int = 5,
                       condition=None) -> None:
    """Decoded postures over a points_per_axis^2 grid of the first two latent axes (others at mid-range)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mid = 0.5 * (model.latent_low + model.latent_high)
    n = points_per_axis
    fig, axes = plt.subplots(n, n, figsize=(1.9 * n, 1.9 * n))
    a0 = np.linspace(model.latent_low[0], model.latent_high[0], n)
    a1 = np.linspace(model.latent_low[1], model.latent_high[1], n) if model.latent_dim > 1 else [mid[0]]
    for row in range(n):
        for col in range(n):
            z = mid.copy()
            z[0] = a0[col]
            if model.latent_dim > 1:
                z[1] = a1[n - 1 - row]
            q = model.decode_numpy(z[None], None if condition is None else [condition])[0]
            ax = axes[row, col]
            draw_hand(ax, posture_keypoints(q))
            ax.set_title(f"z=({z[0]:.2f},{z[1]:.2f})" if model.latent_dim > 1 else f"z={z[0]:.2f}", fontsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)


def _draw_primitives(ax, obj_name: str) -> None:
    """Outline of an object's primitives in its y-z plane (the long axis is +y)."""
    from matplotlib.patches import Circle, Rectangle

    for p in OBJECTS[obj_name].primitives:
        y, z = p.pos[1], p.pos[2]
        rot = quat_to_matrix(p.quat)
        if p.kind == "sphere":
            ax.add_patch(Circle((y, z), p.size[0], fill=False, color="0.4"))
        elif p.kind in ("capsule", "cylinder"):
            r, half = p.size
            extent = abs(rot[1, 2]) * half + (r if p.kind == "capsule" else 0.0)
            ax.add_patch(Rectangle((y - extent, z - r), 2 * extent, 2 * r, fill=False, color="0.4"))
        elif p.kind == "box":
            hy, hz = np.abs(rot[1:, :]) @ np.asarray(p.size)
            ax.add_patch(Rectangle((y - hy, z - hz), 2 * hy, 2 * hz, fill=False, color="0.4"))


def targets_figure(points: dict[str, tuple[np.ndarray, np.ndarray]], targets: dict, path: str | Path, title: str) -> None:
    """Grasp points (coloured by intent) and the two targets on each object (y-z plane, m)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in OBJECTS if n in points]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4))
    axes = np.atleast_1d(axes)
    colors = {"use": "tab:blue", "handoff": "tab:orange"}
    for ax, name in zip(axes, names):
        pts, intents = points[name]
        _draw_primitives(ax, name)
        for intent, color in colors.items():
            sel = intents == intent
            ax.scatter(pts[sel, 1], pts[sel, 2], s=6, alpha=0.6, color=color, label=f"{intent} grasps")
            if intent in targets["objects"].get(name, {}):
                t = targets["objects"][name][intent]
                ax.scatter([t[1]], [t[2]], marker="*", s=260, color=color, edgecolor="k", label=f"{intent} target")
        purity = targets["objects"].get(name, {}).get("purity", {})
        ax.set_title(f"{name}\npurity " + ", ".join(f"{k} {v:.2f}" for k, v in sorted(purity.items())), fontsize=8)
        ax.set_xlabel("y (m, object frame)")
        ax.set_ylabel("z (m)")
        ax.set_aspect("equal")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)


def rmse_figure(rmse: dict[str, dict[int, float]], path: str | Path, title: str) -> None:
    """Held-out reconstruction RMSE (rad) against latent dimension per model kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    for kind, values in rmse.items():
        dims = sorted(values)
        ax.plot(dims, [values[d] for d in dims], "-o", label=kind.upper())
    ax.set_xlabel("latent dimension")
    ax.set_ylabel("held-out RMSE (rad)")
    ax.legend()
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)
