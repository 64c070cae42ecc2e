"""Where an episode starts: the objects on the table and, for the start-state curriculum, the arm
at a pre-grasp pose. A collaborator of ``BatchedGraspEnv`` (one per env batch), given the MuJoCo
data of the env being reset; it draws only from the generators it is handed.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from . import constants as C
from .env_config import EnvConfig
from .grasp_geometry import INTENT_PART_AXIS_OBJ, PART_GRASP_OFFSET_M, palm_down_rotation
from .ik import solve_palm_pose
from .objects import OBJECT_NAMES
from .observation import quat_to_matrix_batch, target_world
from .randomization import footprint_radius_m, spawn_offset_limit_m
from .robot import RobotIndices
from .scene import OBJECT_SLOTS_XY_M, TABLE_CENTER_XY_M, TABLE_HALF_SIZE_M

OBJECT_NOMINAL_YAW_RAD: dict[str, float] = {"hammer": -math.pi / 4, "flashlight": 0.0, "light_bulb": 0.0}
"""Spawn yaw (rad, about world z) before noise. The hammer lies diagonally so that both its
handle (long axis +y) and its head (long axis +x) can be grasped palm-down without a 90 deg
turn of the whole arm."""


class ObjectPlacer:
    """Places the objects (and, on request, the arm at a pre-grasp pose) at an episode's reset."""

    def __init__(self, config: EnvConfig, indices: RobotIndices, targets: np.ndarray):
        self.config = config
        """The env's config (spawn noise, the start-state curriculum); the env swaps it with its own."""
        self.indices = indices
        self.targets = targets
        self._spawn_limits = np.array([
            spawn_offset_limit_m(o, OBJECT_SLOTS_XY_M[0], TABLE_CENTER_XY_M, TABLE_HALF_SIZE_M) for o in OBJECT_NAMES])
        """(objects, 2): largest x/y offsets from the centre slot that keep each object on the table (m)."""
        self._footprint_m = np.array([footprint_radius_m(o) for o in OBJECT_NAMES])
        self._objects_tilted = bool((indices.rest_quat[:, 1:] != 0.0).any())
        """Some object spawns tilted (``PhysicsConfig.objects_at_rest``): its yaw composes with the tilt."""

    def place_objects(self, d: mujoco.MjData, obj: int, rng: np.random.Generator, spawn: np.ndarray,
                      randomized_spawn: bool) -> None:
        """The target object in the centre slot (Gaussian spread, plus the randomization's uniform
        offsets, kept on the table), the others in the side slots, moved outwards where the target
        object reaches towards them."""
        cfg, ix = self.config, self.indices
        centre = OBJECT_SLOTS_XY_M[0]
        others = [k for k in range(len(OBJECT_NAMES)) if k != obj]
        shift_y = 0.0
        for slot, k in enumerate([obj] + others):
            x, y = OBJECT_SLOTS_XY_M[slot]
            yaw = OBJECT_NOMINAL_YAW_RAD[OBJECT_NAMES[k]]
            if slot == 0:
                x, y = (x, y) + rng.normal(0.0, cfg.object_position_noise_m, 2)
                yaw += rng.normal(0.0, cfg.object_yaw_noise_rad)
                if randomized_spawn:
                    limit = self._spawn_limits[k]
                    x = centre[0] + np.clip(x - centre[0] + spawn[0], -limit[0], limit[0])
                    y = centre[1] + np.clip(y - centre[1] + spawn[1], -limit[1], limit[1])
                    yaw += spawn[2]
                    shift_y = y - centre[1]
            elif shift_y * y > 0:  # the target object moved towards this side slot: move it aside
                y_max = TABLE_CENTER_XY_M[1] + TABLE_HALF_SIZE_M[1] - self._footprint_m[k]
                y = float(np.sign(y) * max(abs(y), min(abs(y) + abs(shift_y), y_max)))
            a = ix.object_q[k]
            d.qpos[a : a + 3] = (x, y, ix.rest_z[k] + 0.001)
            if self._objects_tilted:
                mujoco.mju_mulQuat(d.qpos[a + 3 : a + 7], np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]),
                                   ix.rest_quat[k])
            else:
                d.qpos[a + 3 : a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    def place_at_pregrasp(self, m: mujoco.MjModel, d: mujoco.MjData, obj: int, intent: int,
                          rng: np.random.Generator) -> bool:
        """Put the arm of ``d`` at a pre-grasp pose above the intent's target by IK (objects placed,
        hand open). Returns False (arm back at home) if IK does not converge or the hand would
        start in contact with anything."""
        cur, ix = self.config.start_curriculum, self.indices
        a = ix.object_q[obj]
        obj_pos, obj_quat = d.qpos[a:a + 3].copy(), d.qpos[a + 3:a + 7].copy()
        target = target_world(obj_pos[None], obj_quat[None], self.targets[obj, intent][None])[0]
        axis = np.asarray(INTENT_PART_AXIS_OBJ[(OBJECT_NAMES[obj], C.INTENTS[intent])], dtype=float)
        goal_rot = palm_down_rotation(quat_to_matrix_batch(obj_quat[None]), axis[None])[0]
        if cur.aim == "part_grasp":
            along, across = PART_GRASP_OFFSET_M[(OBJECT_NAMES[obj], C.INTENTS[intent])]
            target = target - goal_rot[:, 0] * along - goal_rot[:, 1] * across
        yaw = rng.normal(0.0, cur.yaw_noise_rad)
        c, s = math.cos(yaw), math.sin(yaw)
        goal_rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ goal_rot
        goal = target + np.array([*rng.normal(0.0, cur.position_noise_m, 2), rng.uniform(*cur.height_range_m)])
        home = d.qpos[ix.arm_q].copy()
        result = solve_palm_pose(m, d, ix.arm_q, ix.arm_v, goal, goal_rot)
        mujoco.mj_forward(m, d)
        geoms = d.contact.geom[: d.ncon]
        if result.converged and not (ix.geom_hand_part[geoms] >= 0).any():
            return True
        d.qpos[ix.arm_q] = home
        return False
