"""Arm commands on the wire: twists (ROS) <-> displacements per control period (core).

The policy acts in palm displacements per control period; the graph carries them as
geometry_msgs/Twist (velocity = displacement / period). The trainer's env sends every
displacement through the same round trip, so graph and trainer apply bit-identical
displacements (dividing and multiplying by the period is not exactly the identity in
floating point).
"""

from __future__ import annotations

import functools

import numpy as np


def displacement_to_twist(displacement: np.ndarray, control_period_s: float) -> np.ndarray:
    """(..., 6) [dx, dy, dz (m), axis-angle (rad)] -> (..., 6) [v (m/s), w (rad/s)]."""
    return np.asarray(displacement, dtype=float) / control_period_s


def twist_to_displacement(twist: np.ndarray, control_period_s: float) -> np.ndarray:
    """Inverse of ``displacement_to_twist``."""
    return np.asarray(twist, dtype=float) * control_period_s


def wire_displacement(displacement: np.ndarray, control_period_s: float) -> np.ndarray:
    """The displacement the OSC node applies after the twist round trip (the env uses this)."""
    return twist_to_displacement(displacement_to_twist(displacement, control_period_s), control_period_s)


def twist_array(twist) -> np.ndarray:
    """geometry_msgs/Twist -> (6,) array [linear xyz, angular xyz]."""
    return np.array([twist.linear.x, twist.linear.y, twist.linear.z,
                     twist.angular.x, twist.angular.y, twist.angular.z], dtype=float)


def twist_rejection(twist: np.ndarray, max_linear_m_s: float, max_angular_rad_s: float) -> str:
    """Why a twist must not be executed, or '' when it is fine."""
    if not np.all(np.isfinite(twist)):
        return "twist holds NaN or inf"
    lin, ang = float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))
    if lin > max_linear_m_s:
        return f"linear speed {lin:.3g} m/s exceeds max_linear_m_s {max_linear_m_s}"
    if ang > max_angular_rad_s:
        return f"angular speed {ang:.3g} rad/s exceeds max_angular_rad_s {max_angular_rad_s}"
    return ""


@functools.lru_cache(maxsize=16)
def duplicate_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """The names that occur more than once in a command's name list, in first-seen order (a
    command names each joint once; cached: a sender uses the same list every step)."""
    seen: set[str] = set()
    twice: list[str] = []
    for name in names:
        if name in seen and name not in twice:
            twice.append(name)
        seen.add(name)
    return tuple(twice)
