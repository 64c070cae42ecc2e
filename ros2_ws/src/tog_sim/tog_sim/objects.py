"""The three grasp objects, built from primitives: geometry, frames, parts and surface distance.

This module is the single source of object geometry. The MJCF scene is generated from it,
and the synergy pipeline (synthetic human grasps, grasp targets) imports it, so grasp targets
are expressed in exactly the frame the simulator reports.

Object frame (the frame grasp targets are expressed in): origin and axes as laid out below;
the object's long axis is +y, +z is "up" when the object rests on the table in its spawn
orientation. Lengths in metres, masses in kilograms. Sizes are proposals sized from the
spacing of the paper authors' use / handoff points (``shared/specs/robot_model.md``).

Primitive sizes follow MuJoCo's convention: sphere (radius,), capsule and cylinder
(radius, half_length along the primitive's local z), box (half_x, half_y, half_z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Rotation taking a primitive's local z axis onto the object's +y axis (w, x, y, z).
_Z_TO_Y = (0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
_IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Primitive:
    """One collision/visual shape of an object, posed in the object frame."""

    name: str
    kind: str  # "sphere" | "capsule" | "cylinder" | "box"
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # w, x, y, z (MuJoCo order)
    mass_kg: float
    part: str  # which graspable part it belongs to, e.g. "handle" or "head"


@dataclass(frozen=True)
class ObjectModel:
    """A grasp object: its primitives, graspable parts and placeholder intent targets."""

    name: str
    primitives: tuple[Primitive, ...]
    placeholder_targets: dict  # intent -> (x, y, z) in the object frame; see docstring below
    friction: float = 1.0

    @property
    def mass_kg(self) -> float:
        return float(sum(p.mass_kg for p in self.primitives))

    @property
    def parts(self) -> tuple[str, ...]:
        seen: list[str] = []
        for p in self.primitives:
            if p.part not in seen:
                seen.append(p.part)
        return tuple(seen)

    def part_primitives(self, part: str) -> tuple[Primitive, ...]:
        """Primitives of one part; raise ValueError listing the parts."""
        found = tuple(p for p in self.primitives if p.part == part)
        if not found:
            raise ValueError(f"object {self.name!r} has no part {part!r}; parts: {', '.join(self.parts)}")
        return found

    @property
    def rest_height_m(self) -> float:
        """Height of the object-frame origin above the table lying in the object frame's orientation
        (+z up), the lowest point of any primitive on the table. Objects whose parts differ in radius
        are not at rest there: they tip onto the narrower part (``rest_pose``)."""
        return float(max(-_lowest_z(p) for p in self.primitives))

    @property
    def center_of_mass(self) -> np.ndarray:
        """(3,) centre of mass in the object frame (m): the primitives' centroids weighted by mass."""
        masses = np.array([p.mass_kg for p in self.primitives])
        return masses @ np.array([p.pos for p in self.primitives]) / masses.sum()

    def resting_height_at_tilt(self, tilt_rad: float) -> float:
        """Height (m) of the object-frame origin above the table with the object turned by
        ``tilt_rad`` about its x axis (across the long axis) and lowered onto the table."""
        rot = _x_rotation(tilt_rad)
        return float(max(-_lowest_z(p, rot) for p in self.primitives))

    @property
    def rest_pose(self) -> RestPose:
        """The pose the object settles in on the table (before the spawn yaw): the tilt about its x
        axis that puts its centre of mass lowest with its lowest points on the table, found by a
        grid then golden-section search over +-45 deg (the objects lie along +y, so they tip end
        over end, never about the long axis: a body of revolution rolls neutrally about it)."""
        return _rest_pose(self)

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) from object-frame points (..., 3) to the surface; < 0 inside."""
        return np.min(np.stack([primitive_sdf(p, points) for p in self.primitives]), axis=0)

    def part_surface_distance(self, part: str, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) from points to the surface of one part."""
        return np.min(np.stack([primitive_sdf(p, points) for p in self.part_primitives(part)]), axis=0)


def quat_to_matrix(quat) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class RestPose:
    """An object's settled pose on the table, before the spawn yaw."""

    tilt_rad: float
    """Rotation about the object's x axis (rad)."""
    height_m: float
    """Height of the object-frame origin above the table top (m)."""

    @property
    def quat(self) -> tuple[float, float, float, float]:
        """The tilt as a quaternion (w, x, y, z)."""
        return (math.cos(self.tilt_rad / 2), math.sin(self.tilt_rad / 2), 0.0, 0.0)


def _x_rotation(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


_REST_CACHE: dict[str, RestPose] = {}


def _rest_pose(obj: ObjectModel) -> RestPose:
    if obj.name in _REST_CACHE:
        return _REST_CACHE[obj.name]
    com = obj.center_of_mass

    def com_height(tilt: float) -> float:
        return obj.resting_height_at_tilt(tilt) + float((_x_rotation(tilt) @ com)[2])

    grid = np.radians(np.linspace(-45.0, 45.0, 181))
    k = int(np.argmin([com_height(t) for t in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):  # golden section: the bracket shrinks to ~1e-14 rad
        a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        if com_height(a) < com_height(b):
            hi = b
        else:
            lo = a
    tilt = 0.5 * (lo + hi)
    # A body lying flat on a line or face is at rest untilted: keep 0 where it is as low.
    if com_height(0.0) <= com_height(tilt) + 1e-9:
        tilt = 0.0
    pose = RestPose(tilt_rad=float(tilt), height_m=obj.resting_height_at_tilt(tilt))
    _REST_CACHE[obj.name] = pose
    return pose


def _lowest_z(p: Primitive, frame_rot: np.ndarray | None = None) -> float:
    """Lowest z reached by a primitive, in the object frame or (``frame_rot``) after turning the
    object by that rotation about its origin."""
    rot = quat_to_matrix(p.quat)
    pos = np.asarray(p.pos, dtype=float)
    if frame_rot is not None:
        rot = frame_rot @ rot
        pos = frame_rot @ pos
    axis_z = abs(rot[2, 2])  # z-component of the primitive's local z axis
    if p.kind == "sphere":
        extent = p.size[0]
    elif p.kind == "capsule":
        extent = p.size[0] + p.size[1] * axis_z
    elif p.kind == "cylinder":
        radial = np.sqrt(max(0.0, 1.0 - axis_z**2))
        extent = p.size[0] * radial + p.size[1] * axis_z
    elif p.kind == "box":
        extent = float(np.abs(rot[2, :]) @ np.asarray(p.size))
    else:
        raise ValueError(f"unknown primitive kind {p.kind!r}")
    return float(pos[2] - extent)


def primitive_sdf(p: Primitive, points: np.ndarray) -> np.ndarray:
    """Signed distance (m) from object-frame points (..., 3) to one primitive; < 0 inside."""
    points = np.asarray(points, dtype=float)
    rot = quat_to_matrix(p.quat)
    local = (points - np.asarray(p.pos)) @ rot  # into the primitive's frame
    if p.kind == "sphere":
        return np.linalg.norm(local, axis=-1) - p.size[0]
    if p.kind == "capsule":
        radius, half = p.size
        clamped = local.copy()
        clamped[..., :2] = 0.0
        clamped[..., 2] = np.clip(local[..., 2], -half, half)
        return np.linalg.norm(local - clamped, axis=-1) - radius
    if p.kind == "cylinder":
        radius, half = p.size
        d_radial = np.linalg.norm(local[..., :2], axis=-1) - radius
        d_axial = np.abs(local[..., 2]) - half
        outside = np.linalg.norm(np.stack([np.maximum(d_radial, 0), np.maximum(d_axial, 0)]), axis=0)
        return outside + np.minimum(np.maximum(d_radial, d_axial), 0.0)
    if p.kind == "box":
        q = np.abs(local) - np.asarray(p.size)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    raise ValueError(f"unknown primitive kind {p.kind!r}")


# Hammer: handle capsule r 0.014 with 0.22 m of straight section along +y, head box
# 0.10 (x) x 0.03 (y) x 0.025 (z) across the handle's +y end. Origin on the handle axis.
HAMMER = ObjectModel(
    name="hammer",
    primitives=(
        Primitive("hammer_handle", "capsule", (0.014, 0.11), (0.0, -0.03, 0.0), _Z_TO_Y, 0.15, "handle"),
        Primitive("hammer_head", "box", (0.05, 0.015, 0.0125), (0.0, 0.095, 0.0), _IDENTITY, 0.25, "head"),
    ),
    placeholder_targets={"use": (0.0, -0.05, 0.0), "handoff": (0.0, 0.095, 0.0)},
)

# Flashlight: body cylinder r 0.019, length 0.20, and head cylinder r 0.025, length 0.04,
# both along +y. Origin on the body axis.
FLASHLIGHT = ObjectModel(
    name="flashlight",
    primitives=(
        Primitive("flashlight_body", "cylinder", (0.019, 0.10), (0.0, -0.02, 0.0), _Z_TO_Y, 0.11, "body"),
        Primitive("flashlight_head", "cylinder", (0.025, 0.02), (0.0, 0.10, 0.0), _Z_TO_Y, 0.04, "head"),
    ),
    placeholder_targets={"use": (0.0, -0.02, 0.0), "handoff": (0.0, 0.10, 0.0)},
)

# Light bulb: glass sphere r 0.03 on a base cylinder r 0.013, length 0.03, along +y.
# Origin between the two on the axis.
LIGHT_BULB = ObjectModel(
    name="light_bulb",
    primitives=(
        Primitive("light_bulb_glass", "sphere", (0.03,), (0.0, 0.02, 0.0), _IDENTITY, 0.035, "glass"),
        Primitive("light_bulb_base", "cylinder", (0.013, 0.015), (0.0, -0.025, 0.0), _Z_TO_Y, 0.015, "base"),
    ),
    placeholder_targets={"use": (0.0, 0.02, 0.0), "handoff": (0.0, -0.025, 0.0)},
)
"""Placeholder intent targets (object frame, m): the centre of the part people grasp for
that intent (hammer: handle to use, head to hand over). They stand in until the synergy
pipeline's k-means targets artifact exists, and are named as placeholders wherever used."""

OBJECTS: dict[str, ObjectModel] = {o.name: o for o in (HAMMER, FLASHLIGHT, LIGHT_BULB)}
OBJECT_NAMES: tuple[str, ...] = tuple(OBJECTS)
"""Object names, in the order of the object one-hot observation."""


def get_object(name: str) -> ObjectModel:
    """Return the object model called ``name``; raise ValueError listing the valid names."""
    try:
        return OBJECTS[name]
    except KeyError:
        raise ValueError(f"unknown object {name!r}; valid objects: {', '.join(OBJECT_NAMES)}") from None
