"""Grasp types from the GRASP taxonomy, each with its own nonlinear joint coupling.

Feix, Romero, Schmiedmayer, Dollar and Kragic, "The GRASP Taxonomy of Human Grasp Types",
IEEE Trans. Human-Machine Systems 46(1), 2016. Numbers in brackets are the taxonomy's ids.

Each type drives every joint along a closing path parameterised by one closure value
c in [0, 1]: joint = rest + (closed - rest) * c ** warp (+ bump * sin(pi c) where given). The
warps differ per joint and per type, so the coupling between joints is nonlinear and differs
between types (a wrap closes the MCP first and curls the distal joints late; a pinch flexes
the MCP and keeps the DIP nearly straight, bulging in mid-closure). The generator closes
each touching finger along its path until it meets the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointPath:
    """Closing path of one chain: angles (rad) at c=0 and c=1, per-joint warp exponents."""

    rest: tuple[float, ...]
    closed: tuple[float, ...]
    warp: tuple[float, ...]
    bump: tuple[float, ...] | None = None
    """Optional extra angle (rad) times sin(pi c): a joint that flexes then straightens."""

    def angles(self, closure: np.ndarray, amplitude: float = 1.0, warp_scale: np.ndarray | float = 1.0) -> np.ndarray:
        """Joint angles (..., n_joints) at closure values (...,)."""
        c = np.clip(np.asarray(closure, dtype=float), 0.0, 1.0)[..., None]
        rest, closed = np.asarray(self.rest), np.asarray(self.closed)
        warp = np.asarray(self.warp) * warp_scale
        out = rest + amplitude * (closed - rest) * c ** warp
        if self.bump is not None:
            out = out + amplitude * np.asarray(self.bump) * np.sin(np.pi * c)
        return out


@dataclass(frozen=True)
class GraspType:
    """One taxonomy grasp type and how the synthetic hand performs it."""

    name: str
    feix_id: int
    touching: tuple[str, ...]
    """Fingers whose tips must end within the contact tolerance of the surface."""
    finger_path: JointPath
    """MCP, PIP, DIP path shared by the long fingers (index, middle, ring, little)."""
    thumb_path: JointPath
    """Palmar abduction, CMC flexion, MCP, IP path of the thumb."""
    finger_amplitude: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Per long finger multiplier of the path's flexion (index, middle, ring, little)."""
    abduction_rad: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Extra MCP abduction per long finger (+ toward the thumb)."""
    palm_arch: float = 0.3
    passive_closure: float = 0.3
    """Closure of the fingers that are not touching (reduced if they would penetrate)."""
    placement: str = "palm"
    """"palm": the palm skin rests on the surface; "pinch": the fingertips converge on the part's centre."""
    pinch_depth_max_m: float = 0.02
    """For pinch placement: how far inside the surface the fingertips aim, at most (m)."""


GRASP_TYPES: dict[str, GraspType] = {
    t.name: t
    for t in (
        GraspType(
            "large_diameter", 1, ("thumb", "index", "middle", "ring", "little"),
            JointPath((0.05, 0.10, 0.05), (1.30, 1.45, 0.85), (0.8, 1.3, 1.8)),
            JointPath((0.35, 0.0, 0.05, 0.05), (1.05, 0.70, 0.75, 0.90), (0.6, 1.0, 1.4, 1.6)),
            palm_arch=0.3,
        ),
        GraspType(
            "medium_wrap", 3, ("thumb", "index", "middle", "ring", "little"),
            JointPath((0.05, 0.10, 0.05), (1.55, 1.75, 1.05), (0.6, 1.0, 1.3)),
            JointPath((0.10, 0.0, 0.05, 0.05), (0.70, 1.10, 0.95, 1.10), (1.0, 0.7, 1.2, 1.4)),
            finger_amplitude=(0.95, 1.0, 1.0, 1.05),
            abduction_rad=(-0.05, 0.0, 0.05, 0.1),
            palm_arch=0.6,
        ),
        GraspType(
            "power_sphere", 11, ("thumb", "index", "middle", "ring", "little"),
            JointPath((0.05, 0.10, 0.05), (1.35, 1.35, 0.85), (1.0, 1.4, 1.7)),
            JointPath((0.50, 0.0, 0.05, 0.05), (1.20, 0.80, 0.70, 0.80), (0.7, 1.1, 1.3, 1.5)),
            abduction_rad=(0.12, 0.02, -0.12, -0.25),
            palm_arch=0.85,
        ),
        GraspType(
            "precision_sphere", 13, ("thumb", "index", "middle", "ring", "little"),
            JointPath((0.10, 0.10, 0.05), (1.20, 1.10, 0.45), (1.0, 1.2, 1.0), bump=(0.0, 0.0, 0.2)),
            JointPath((0.60, 0.0, 0.05, 0.05), (1.30, 0.90, 0.60, 0.50), (0.7, 1.0, 1.2, 1.0)),
            abduction_rad=(0.15, 0.03, -0.15, -0.30),
            palm_arch=0.7,
            placement="pinch",
            pinch_depth_max_m=0.03,
        ),
        GraspType(
            "tripod", 14, ("thumb", "index", "middle"),
            JointPath((0.10, 0.15, 0.05), (1.25, 1.05, 0.35), (0.9, 1.1, 1.0), bump=(0.0, 0.0, 0.3)),
            JointPath((0.60, 0.0, 0.05, 0.05), (1.30, 1.00, 0.55, 0.40), (0.8, 0.9, 1.1, 1.2)),
            finger_amplitude=(1.0, 1.05, 1.1, 1.1),
            abduction_rad=(-0.05, -0.05, 0.0, 0.0),
            palm_arch=0.4,
            passive_closure=0.55,
            placement="pinch",
        ),
        GraspType(
            "palmar_pinch", 9, ("thumb", "index"),
            JointPath((0.10, 0.10, 0.05), (1.20, 0.95, 0.20), (1.1, 0.9, 1.0), bump=(0.0, 0.0, 0.35)),
            JointPath((0.55, 0.0, 0.05, 0.05), (1.25, 0.85, 0.45, 0.30), (0.8, 1.0, 1.0, 1.2)),
            abduction_rad=(0.0, 0.0, 0.0, 0.0),
            palm_arch=0.2,
            passive_closure=0.25,
            placement="pinch",
            pinch_depth_max_m=0.015,
        ),
        GraspType(
            "lateral_pinch", 16, ("thumb",),
            JointPath((0.20, 0.30, 0.10), (1.35, 1.60, 0.95), (0.7, 1.0, 1.4)),
            JointPath((0.10, 0.0, 0.05, 0.05), (0.35, 0.85, 0.55, 0.35), (1.3, 0.8, 1.0, 1.1)),
            finger_amplitude=(0.85, 1.0, 1.05, 1.1),
            palm_arch=0.3,
            passive_closure=0.85,
            placement="pinch",
            pinch_depth_max_m=0.012,
        ),
    )
}
GRASP_TYPE_NAMES: tuple[str, ...] = tuple(GRASP_TYPES)


def get_grasp_type(name: str) -> GraspType:
    """The grasp type called ``name``; raise ValueError listing the valid names."""
    try:
        return GRASP_TYPES[name]
    except KeyError:
        raise ValueError(f"unknown grasp type {name!r}; valid types: {', '.join(GRASP_TYPE_NAMES)}") from None
