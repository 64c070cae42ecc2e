"""Sampling surface points and local frames on tog_sim primitives (object frame, metres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tog_sim.objects import ObjectModel, Primitive, primitive_sdf, quat_to_matrix

_UP_MIN = -0.3
"""Surface normals pointing further down than this (z component) face the table: not approached."""
_FREE_MARGIN_M = 0.006
"""A sampled point must be at least this far from the object's other primitives."""


@dataclass(frozen=True)
class SurfaceFrame:
    """A point on a part's surface with its outward normal, the part's long axis and centre line."""

    point: np.ndarray
    normal: np.ndarray
    axis: np.ndarray
    center: np.ndarray
    """Point on the part's centre line (axis) or centre beneath ``point``."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _random_tangent(normal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    v -= (v @ normal) * normal
    return _unit(v)


def sample_primitive_frame(prim: Primitive, rng: np.random.Generator, axial_margin_m: float = 0.045) -> SurfaceFrame:
    """One surface frame on ``prim`` (no check against other primitives, see sample_part_frame)."""
    rot = quat_to_matrix(prim.quat)
    pos = np.asarray(prim.pos, dtype=float)
    if prim.kind in ("capsule", "cylinder"):
        radius, half = prim.size
        margin = min(axial_margin_m, 0.5 * half)
        u = rng.uniform(-half + margin, half - margin)
        phi = rng.uniform(-np.pi, np.pi)
        normal_local = np.array([np.cos(phi), np.sin(phi), 0.0])
        point = pos + rot @ (radius * normal_local + np.array([0.0, 0.0, u]))
        center = pos + rot @ np.array([0.0, 0.0, u])
        return SurfaceFrame(point, rot @ normal_local, rot[:, 2].copy(), center)
    if prim.kind == "sphere":
        normal = _unit(rng.normal(size=3))
        return SurfaceFrame(pos + prim.size[0] * normal, normal, _random_tangent(normal, rng), pos.copy())
    if prim.kind == "box":
        half = np.asarray(prim.size, dtype=float)
        areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
        axis_id = int(rng.choice(3, p=areas / areas.sum()))
        sign = rng.choice([-1.0, 1.0])
        local = rng.uniform(-0.8, 0.8, size=3) * half
        local[axis_id] = sign * half[axis_id]
        normal_local = np.zeros(3)
        normal_local[axis_id] = sign
        others = [i for i in range(3) if i != axis_id]
        long_id = others[int(np.argmax(half[others]))]
        axis_local = np.zeros(3)
        axis_local[long_id] = 1.0
        center_local = local.copy()
        center_local[axis_id] = 0.0
        return SurfaceFrame(pos + rot @ local, rot @ normal_local, rot @ axis_local, pos + rot @ center_local)
    raise ValueError(f"unknown primitive kind {prim.kind!r}")


def sample_part_frame(obj: ObjectModel, part: str, rng: np.random.Generator, max_tries: int = 200) -> SurfaceFrame:
    """A surface frame on ``part`` that faces away from the table and from the other parts."""
    prims = obj.part_primitives(part)
    others = [p for p in obj.primitives if p not in prims]
    for _ in range(max_tries):
        prim = prims[int(rng.integers(len(prims)))]
        frame = sample_primitive_frame(prim, rng)
        if frame.normal[2] < _UP_MIN:
            continue
        if others and min(float(primitive_sdf(o, frame.point)) for o in others) < _FREE_MARGIN_M:
            continue
        return frame
    raise RuntimeError(f"no free surface point found on {obj.name}/{part} in {max_tries} tries")


def sample_object_surface(obj: ObjectModel, n_points: int, rng: np.random.Generator) -> np.ndarray:
    """Points (n, 3) on the object's outer surface (not inside other primitives), area-agnostic."""
    points: list[np.ndarray] = []
    while len(points) < n_points:
        prim = obj.primitives[int(rng.integers(len(obj.primitives)))]
        frame = sample_primitive_frame(prim, rng, axial_margin_m=0.0)
        if float(obj.surface_distance(frame.point)) > -1e-6:
            points.append(frame.point)
    return np.stack(points)
