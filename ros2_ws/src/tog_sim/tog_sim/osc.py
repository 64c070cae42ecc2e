"""Operational space controller (OSC) for the Gen3 arm, vectorized over envs.

Knows nothing of the task: it gets a model handle, the arm joint names and the controlled
site, and turns a desired displacement of that site into arm joint torques:

    F   = Lambda (kp * e - kd * v)                       operational-space force (6,)
    tau = J^T F + N^T M (kp_null (q_home - q) - kd_null qd) + bias

with e = [position displacement (m), axis-angle rotation (rad)] of the controlled site, in
the robot base (= world) frame, v = J qd its twist, Lambda = (J M^-1 J^T)^-1, N the
dynamically consistent null-space projector, bias = Coriolis + gravity (qfrc_bias), and
kd = 2 sqrt(kp) * damping_ratio (robosuite's OSC_POSE form). Torques are clipped to the
published effort limits.

Controlled frame: ``constants.PALM_SITE`` (the grasp centre in front of the palm face,
+z the palm normal, +x along the fingers).

Use: ``gather(data, k, buffers)`` copies one env's Jacobian, arm mass matrix, bias and arm
state into row k of an ``OSCBuffers``; ``torques(buffers, displacement)`` computes all envs
at once. The env gathers inside its physics worker threads. The ROS OSC node computes a joint
state's terms when the state arrives (``state_terms_for_data``, while the policy works on the
same state) and only the command's part when the twist follows (``torques_for_terms``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from . import constants as C


@dataclass(frozen=True)
class OSCConfig:
    """Gains of the operational space controller."""

    kp_position: float = 150.0
    """Position stiffness (1/s^2 after the Lambda scaling; robosuite default 150, authors 200)."""
    kp_orientation: float = 150.0
    """Orientation stiffness (1/s^2 after the Lambda scaling)."""
    damping_ratio: float = 1.0
    """kd = 2 sqrt(kp) * damping_ratio (1 = critical damping)."""
    kp_null: float = 10.0
    """Null-space posture stiffness towards the home configuration (1/s^2)."""
    null_damping_ratio: float = 1.0
    """Null-space damping ratio."""
    lambda_regularization: float = 1e-4
    """Added to J M^-1 J^T before inversion (keeps Lambda finite near singularities)."""

    def __post_init__(self) -> None:
        for name in ("kp_position", "kp_orientation", "damping_ratio", "kp_null"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


class OSCBuffers:
    """Preallocated per-env inputs of the OSC (row k = env k)."""

    def __init__(self, num_envs: int, num_arm_joints: int = 7):
        n, j = num_envs, num_arm_joints
        self.jacobian = np.zeros((n, 6, j))
        self.mass = np.zeros((n, j, j))
        self.bias = np.zeros((n, j))
        self.arm_qpos = np.zeros((n, j))
        self.arm_qvel = np.zeros((n, j))


class OperationalSpaceController:
    """OSC on ``arm_joint_names`` controlling the frame of ``site_name`` (see module docstring)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        config: OSCConfig | None = None,
        arm_joint_names: tuple[str, ...] = C.ARM_JOINT_NAMES,
        arm_actuator_names: tuple[str, ...] = C.ARM_ACTUATOR_NAMES,
        site_name: str = C.PALM_SITE,
        home_qpos: tuple[float, ...] = C.ARM_HOME_QPOS_RAD,
    ):
        self.model = model
        self.config = config or OSCConfig()
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
        if self.site_id < 0:
            raise ValueError(f"site {site_name!r} not in the model")
        joint_ids = [model.joint(n).id for n in arm_joint_names]
        self.dof_index = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self.qpos_index = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self.actuator_index = np.array([model.actuator(n).id for n in arm_actuator_names])
        self.torque_limit = model.actuator_ctrlrange[self.actuator_index, 1].copy()
        self.home_qpos = np.asarray(home_qpos, dtype=float)
        c = self.config
        self.kp = np.array([c.kp_position] * 3 + [c.kp_orientation] * 3)
        self.kd = 2.0 * np.sqrt(self.kp) * c.damping_ratio
        self.kd_null = 2.0 * np.sqrt(c.kp_null) * c.null_damping_ratio
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._full_mass = np.zeros((model.nv, model.nv))
        self._ix = np.ix_(self.dof_index, self.dof_index)
        # Contiguous dofs (the usual case): slices instead of fancy indexing, cheaper per env.
        contiguous = np.array_equal(self.dof_index, np.arange(self.dof_index[0], self.dof_index[0] + len(self.dof_index)))
        self._dofs = slice(int(self.dof_index[0]), int(self.dof_index[-1]) + 1) if contiguous else self.dof_index
        self._block = (self._dofs, self._dofs) if contiguous else self._ix

    def gather(self, data: mujoco.MjData, k: int, buffers: OSCBuffers) -> None:
        """Copy env k's arm Jacobian, mass matrix, bias and state into ``buffers`` row k.

        Requires positions and velocities forwarded (mj_forward or mj_step1). Not thread-safe
        per controller: use one controller per worker thread (``copy_for_thread``).
        """
        mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, self.site_id)
        buffers.jacobian[k, :3] = self._jacp[:, self._dofs]
        buffers.jacobian[k, 3:] = self._jacr[:, self._dofs]
        mujoco.mj_fullM(self.model, data, self._full_mass)
        buffers.mass[k] = self._full_mass[self._block]
        buffers.bias[k] = data.qfrc_bias[self._dofs]
        buffers.arm_qpos[k] = data.qpos[self.qpos_index]
        buffers.arm_qvel[k] = data.qvel[self._dofs]

    def copy_for_thread(self) -> OperationalSpaceController:
        """A controller with its own scratch arrays (for gathering in another thread)."""
        return OperationalSpaceController.__new__(OperationalSpaceController)._init_from(self)

    def _init_from(self, other: OperationalSpaceController) -> OperationalSpaceController:
        self.__dict__.update(other.__dict__)
        self._jacp = np.zeros_like(other._jacp)
        self._jacr = np.zeros_like(other._jacr)
        self._full_mass = np.zeros_like(other._full_mass)
        return self

    def torques(self, buffers: OSCBuffers, displacement: np.ndarray, rows: slice | None = None) -> np.ndarray:
        """Arm torques (N, 7) in N m for displacements (N, 6) = [dpos (m), axis-angle (rad)].

        The displacement is of the controlled site, in the base frame, relative to its
        current pose. ``rows`` selects a subset of the buffers' envs (default all).
        """
        return command_torques(self.state_terms(buffers, rows), displacement, self.kp, self.kd, self.torque_limit)

    def state_terms(self, buffers: OSCBuffers, rows: slice | None = None) -> OSCStateTerms:
        """The law's terms that depend on the gathered state only (``osc_state_terms``): computed
        once a state is known, they answer any displacement with ``command_torques``."""
        sel = slice(None) if rows is None else rows
        return osc_state_terms(
            buffers.jacobian[sel],
            buffers.mass[sel],
            buffers.bias[sel],
            buffers.arm_qpos[sel],
            buffers.arm_qvel[sel],
            self.config.kp_null,
            self.kd_null,
            self.home_qpos,
            self.config.lambda_regularization,
        )

    def state_terms_for_data(self, data: mujoco.MjData) -> OSCStateTerms:
        """Single-env (ROS OSC node): the state terms of ``data`` (forwarded, see ``gather``)."""
        buffers = OSCBuffers(1, len(self.dof_index))
        self.gather(data, 0, buffers)
        return self.state_terms(buffers)

    def torques_for_terms(self, terms: OSCStateTerms, displacement: np.ndarray) -> np.ndarray:
        """Single-env: torques (7,) for one displacement (6,) from ``state_terms_for_data``'s terms."""
        return command_torques(terms, np.asarray(displacement, dtype=float).reshape(1, 6), self.kp, self.kd,
                               self.torque_limit)[0]

    def torques_for_data(self, data: mujoco.MjData, displacement: np.ndarray) -> np.ndarray:
        """Single-env convenience: torques (7,) for one displacement (6,)."""
        return self.torques_for_terms(self.state_terms_for_data(data), displacement)


def forward_for_osc(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """The part of ``mj_forward`` that ``OperationalSpaceController.gather`` reads: kinematics and
    the Jacobian's frames, the joint-space inertia and the bias forces of the positions and
    velocities in ``data``, without collision detection, constraints or accelerations. The OSC
    node runs it on every joint state it answers: 15.5 us against mj_forward's 48.7,
    and what it gathers is bit for bit mj_forward's (``tests/test_sim_osc.py``)."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_makeM(model, data)
    mujoco.mj_comVel(model, data)
    mujoco.mj_rne(model, data, 0, data.qfrc_bias)


class OSCStateTerms(NamedTuple):
    """The OSC law's state-only terms of N envs (``osc_state_terms``)."""

    lam: np.ndarray
    """(N, 6, 6) operational-space inertia Lambda."""
    jt: np.ndarray
    """(N, J, 6) the Jacobian transposed."""
    twist: np.ndarray
    """(N, 6) the controlled site's twist J qd."""
    null_torque: np.ndarray
    """(N, J) the null-space posture torque N^T M (kp_null (q_home - q) - kd_null qd)."""
    bias: np.ndarray
    """(N, J) Coriolis + gravity."""


def osc_state_terms(
    jacobian: np.ndarray,
    mass: np.ndarray,
    bias: np.ndarray,
    qpos: np.ndarray,
    qvel: np.ndarray,
    kp_null: float,
    kd_null: float,
    home_qpos: np.ndarray,
    regularization: float = 1e-4,
) -> OSCStateTerms:
    """The part of the law (module docstring) that the state alone fixes: all of it but the
    displacement's wrench. Shapes: jacobian (N,6,J), mass (N,J,J), rest (N,J)."""
    mass_inv = np.linalg.inv(mass)
    jt = np.swapaxes(jacobian, 1, 2)
    lambda_inv = jacobian @ mass_inv @ jt + regularization * np.eye(6)
    lam = np.linalg.inv(lambda_inv)
    twist = np.einsum("nij,nj->ni", jacobian, qvel)
    # Dynamically consistent null space: N^T = I - J^T Jbar^T, Jbar = M^-1 J^T Lambda.
    jbar = mass_inv @ jt @ lam
    null_proj_t = np.eye(jacobian.shape[2]) - jt @ np.swapaxes(jbar, 1, 2)
    posture = np.einsum("nij,nj->ni", mass, kp_null * (home_qpos - qpos) - kd_null * qvel)
    return OSCStateTerms(lam, jt, twist, np.einsum("nij,nj->ni", null_proj_t, posture), bias)


def command_torques(terms: OSCStateTerms, displacement: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                    torque_limit: np.ndarray) -> np.ndarray:
    """Torques (N, J) for displacements (N, 6) from the state's terms, clipped to the limits."""
    wrench = np.einsum("nij,nj->ni", terms.lam, kp * displacement - kd * terms.twist)
    tau = np.einsum("nij,nj->ni", terms.jt, wrench)
    tau = tau + terms.null_torque + terms.bias
    return np.clip(tau, -torque_limit, torque_limit)


def rotation_error_axis_angle(desired_rot: np.ndarray, current_rot: np.ndarray) -> np.ndarray:
    """Axis-angle (N,3) rotating ``current_rot`` (N,3,3) onto ``desired_rot`` (N,3,3), world frame."""
    rel = desired_rot @ np.swapaxes(current_rot, 1, 2)
    return matrix_to_axis_angle(rel)


def matrix_to_axis_angle(rot: np.ndarray) -> np.ndarray:
    """Axis-angle vectors (N,3) of rotation matrices (N,3,3); angle in [0, pi]."""
    cos = np.clip((np.trace(rot, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.stack([rot[:, 2, 1] - rot[:, 1, 2], rot[:, 0, 2] - rot[:, 2, 0], rot[:, 1, 0] - rot[:, 0, 1]], -1)
    sin = np.sin(angle)
    small = sin < 1e-6
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small, 1.0, sin)))
    out = axis * scale[:, None]
    # Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
    near_pi = small & (cos < 0)
    if np.any(near_pi):
        for k in np.flatnonzero(near_pi):
            sym = (rot[k] + np.eye(3)) / 2.0
            col = int(np.argmax(np.diag(sym)))
            ax = sym[:, col] / np.sqrt(max(sym[col, col], 1e-12))
            out[k] = ax * np.pi
    return out


def axis_angle_to_matrix(vec: np.ndarray) -> np.ndarray:
    """Rotation matrices (N,3,3) of axis-angle vectors (N,3) (Rodrigues)."""
    angle = np.linalg.norm(vec, axis=1)
    axis = vec / np.where(angle > 1e-12, angle, 1.0)[:, None]
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    zero = np.zeros_like(x)
    skew = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(-1, 3, 3)
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * skew + (1 - c) * (skew @ skew)
