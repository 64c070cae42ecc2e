"""Damped least-squares inverse kinematics of the palm site over the arm joints (kinematics only).

Used to place the arm at a geometric start pose (the start-state curriculum's pre-grasp pose):
no physics is stepped, only ``mj_kinematics`` + ``mj_comPos`` + ``mj_jacSite`` on the given data.

    ok, err = solve_palm_pose(model, data, arm_qpos_adr, arm_dof_adr, goal_pos, goal_rot)
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from . import constants as C


@dataclass(frozen=True)
class IKResult:
    """Outcome of ``solve_palm_pose``."""

    converged: bool
    """Position error below ``tolerance_m`` and rotation error below ``tolerance_rad``."""
    position_error_m: float
    """Remaining palm-site position error (m)."""
    rotation_error_rad: float
    """Remaining palm-site rotation error (rad)."""
    iterations: int
    """Iterations used."""


def _rotation_error(goal_rot: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Axis-angle (3,) rotating ``rot`` onto ``goal_rot`` (world frame)."""
    quat_err = np.empty(4)
    mujoco.mju_mat2Quat(quat_err, (goal_rot @ rot.T).reshape(-1))
    err = np.empty(3)
    mujoco.mju_quat2Vel(err, quat_err, 1.0)
    return err


def solve_palm_pose(model: mujoco.MjModel, data: mujoco.MjData, arm_qpos_adr: np.ndarray,
                    arm_dof_adr: np.ndarray, goal_pos: np.ndarray, goal_rot: np.ndarray,
                    max_iterations: int = 100, damping: float = 1e-3, tolerance_m: float = 1e-3,
                    tolerance_rad: float = 1e-2) -> IKResult:
    """Move ``data.qpos[arm_qpos_adr]`` so that PALM_SITE reaches ``goal_pos`` (3,) m with
    orientation ``goal_rot`` (3, 3), starting from the qpos in ``data``. Joint limits of limited
    joints are respected by clipping. Leaves ``data`` kinematically forwarded."""
    site = model.site(C.PALM_SITE).id
    jac_p = np.zeros((3, model.nv))
    jac_r = np.zeros((3, model.nv))
    limited = model.jnt_limited.astype(bool)
    arm_joints = [int(np.flatnonzero(model.jnt_qposadr == a)[0]) for a in arm_qpos_adr]
    lows = np.array([model.jnt_range[j, 0] if limited[j] else -np.inf for j in arm_joints])
    highs = np.array([model.jnt_range[j, 1] if limited[j] else np.inf for j in arm_joints])
    pos_err = rot_err = np.inf
    for it in range(max_iterations):
        mujoco.mj_kinematics(model, data)
        pos = data.site_xpos[site]
        rot = data.site_xmat[site].reshape(3, 3)
        e_pos = goal_pos - pos
        e_rot = _rotation_error(goal_rot, rot)
        pos_err, rot_err = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
        if pos_err < tolerance_m and rot_err < tolerance_rad:
            return IKResult(True, pos_err, rot_err, it)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jac_p, jac_r, site)
        jac = np.vstack([jac_p[:, arm_dof_adr], jac_r[:, arm_dof_adr]])
        err = np.concatenate([e_pos, e_rot])
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), err)
        q = data.qpos[arm_qpos_adr] + np.clip(step, -0.2, 0.2)
        data.qpos[arm_qpos_adr] = np.clip(q, lows, highs)
    mujoco.mj_kinematics(model, data)
    return IKResult(False, pos_err, rot_err, max_iterations)
