"""The grasp task over named measurements: reward terms, lift and success, divergence. No MuJoCo.

    task = GraspTask(env_config)
    diverged = task.diverged(physics_warning, qpos, qvel, penetration_m)
    outcome = task.step(measurements, touching, grasping, diverged, lift_streak, episode_step)

Success: the target object raised at least ``lift_threshold_m`` above its resting height while
touching the hand, over the whole last ``success_hold_s`` of the episode, with no divergence.
Divergence: a non-finite state, a MuJoCo instability warning, a contact deeper than
``divergence_penetration_m`` or a joint speed beyond ``divergence_qvel``. A diverged step earns 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .arrays import nan_to_num
from .rewards import compute_reward, is_lifted
from .robot import Measurements


@dataclass(frozen=True)
class TaskStep:
    """The task's verdict on one control step of N envs."""

    reward: np.ndarray
    """(N,) sum of the weighted terms (0 where diverged)."""
    terms: dict[str, np.ndarray]
    """Weighted reward terms, name -> (N,)."""
    lifted: np.ndarray
    """(N,) lifted now (and not diverged)."""
    lift_streak: np.ndarray
    """(N,) consecutive lifted steps up to now."""
    time_limit: np.ndarray
    """(N,) the episode reached its time limit (and did not diverge)."""
    done: np.ndarray
    """(N,) time limit or divergence."""
    success: np.ndarray
    """(N,) time limit with the object lifted over the whole hold."""


class GraspTask:
    """Reward, success and divergence of the grasp task (see the module docstring)."""

    def __init__(self, config):
        """``config``: an EnvConfig (reward scales, lift threshold, hold, divergence limits, timing)."""
        self.config = config
        self.hold_steps = max(1, int(math.ceil(config.success_hold_s * config.control_hz - 1e-9)))
        self.episode_steps = config.episode_steps

    def diverged(self, physics_warning: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
                 penetration_m: np.ndarray) -> np.ndarray:
        """(N,) bool: the physics of each env blew up (see the module docstring)."""
        cfg = self.config
        return (
            physics_warning
            | ~np.isfinite(qpos).all(axis=1)
            | ~np.isfinite(qvel).all(axis=1)
            | (penetration_m > cfg.divergence_penetration_m)
            | (np.abs(nan_to_num(qvel, nan=np.inf)).max(axis=1) > cfg.divergence_qvel)
        )

    def step(self, m: Measurements, touching: np.ndarray, grasping: np.ndarray, diverged: np.ndarray,
             lift_streak: np.ndarray, episode_step: np.ndarray, clear_of_table: np.ndarray | None = None,
             intent_correct: np.ndarray | None = None, score: bool = True) -> TaskStep:
        """Reward and episode verdict after a control step; ``lift_streak`` is the streak before it;
        ``clear_of_table``: neither the object nor the hand touches the table (for the clearance gate);
        ``intent_correct``: the grasp point is nearest the commanded intent's target (for the intent gate);
        ``score=False``: the verdict only (reward zeros, no terms), for callers that read no reward."""
        cfg = self.config
        lifted_now = is_lifted(m.lift_height_m, touching, cfg.lift_threshold_m) & ~diverged
        streak = np.where(lifted_now, lift_streak + 1, 0)
        if score:
            reward, terms = compute_reward(cfg.reward, m.grasp_tips, m.palm_pos, m.palm_normal, m.target,
                                           m.lift_height_m, lifted_now, touching, grasping, clear_of_table,
                                           intent_correct)
            reward = np.where(diverged, 0.0, nan_to_num(reward))
            terms = {k: np.where(diverged, 0.0, nan_to_num(v)) for k, v in terms.items()}
        else:
            reward, terms = np.zeros(len(diverged)), {}
        time_limit = (episode_step >= self.episode_steps) & ~diverged
        done = time_limit | diverged
        success = time_limit & (streak >= self.hold_steps)
        return TaskStep(reward, terms, lifted_now, streak, time_limit, done, success)
