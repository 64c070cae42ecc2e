"""A stand-in object pose estimator for the graph: the camera model of the training randomization,
applied to a stream of object poses with honest stamps.

The trainer's env applies ``randomization.PerceptionModel`` inside its observation (the pose an
actor sees is ``latency`` steps old). A perception node in a robot stack instead publishes each
estimate with the stamp of the frame it was computed from, later than that frame, and publishes
nothing while it loses track. ``PoseEstimator`` does that over the same fields and draws: per
episode a latency of 0..``perception_max_latency_steps`` frames and a bias (position, rotation)
per object; per frame noise; dropouts that skip 1..``perception_dropout_max_steps`` frames.
ROS-free: ``tog_sim.nodes.perceive`` is its node.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .randomization import RandomizationConfig, quat_mul, rotvec_quat


@dataclass(frozen=True)
class PoseEstimate:
    """One published estimate: the stamp of the frame it describes and the estimated poses."""

    stamp_ns: int
    positions: np.ndarray
    """(K, 3) m, base frame."""
    quats: np.ndarray
    """(K, 4) unit quaternions w-x-y-z, w >= 0."""


class PoseEstimator:
    """Turns true object poses, frame by frame, into the estimates a camera pipeline would publish."""

    def __init__(self, config: RandomizationConfig, num_objects: int, rng: np.random.Generator):
        self.config = config
        self.num_objects = num_objects
        self._rng = rng
        self._frames: deque[tuple[int, np.ndarray, np.ndarray]] = deque(maxlen=config.perception_max_latency_steps + 1)
        self.latency_frames = 0
        self._bias_pos = np.zeros((num_objects, 3))
        self._bias_quat = np.tile([1.0, 0.0, 0.0, 0.0], (num_objects, 1))
        self._skip = 0
        self.dropped_frames = 0
        """Frames not published because of a dropout, since construction."""
        self.new_episode()

    def new_episode(self) -> None:
        """Draw a new episode's latency and biases; forget earlier frames."""
        c, rng = self.config, self._rng
        self.latency_frames = int(rng.integers(0, c.perception_max_latency_steps + 1))
        self._bias_pos = rng.normal(0.0, 1.0, (self.num_objects, 3)) * c.perception_position_bias_m
        self._bias_quat = rotvec_quat(rng.normal(0.0, 1.0, (self.num_objects, 3)) * c.perception_rotation_bias_rad)
        self._frames.clear()
        self._skip = 0

    def estimate(self, stamp_ns: int, positions: np.ndarray, quats: np.ndarray) -> PoseEstimate | None:
        """The estimate to publish when the frame ``stamp_ns`` with true poses ``positions`` (K, 3)
        and ``quats`` (K, 4, w-x-y-z) arrives: the frame ``latency_frames`` back (the oldest held
        at an episode's start), biased and noised; None during a dropout."""
        c, rng = self.config, self._rng
        positions = np.asarray(positions, dtype=float).reshape(self.num_objects, 3)
        quats = np.asarray(quats, dtype=float).reshape(self.num_objects, 4)
        self._frames.append((int(stamp_ns), positions.copy(), quats.copy()))
        noise_pos = rng.normal(0.0, 1.0, (self.num_objects, 3)) * c.perception_position_noise_m
        noise_quat = rotvec_quat(rng.normal(0.0, 1.0, (self.num_objects, 3)) * c.perception_rotation_noise_rad)
        starts_dropout = rng.random() < c.perception_dropout_rate
        length = int(rng.integers(1, max(c.perception_dropout_max_steps, 1) + 1))
        if self._skip > 0:
            self._skip -= 1
            self.dropped_frames += 1
            return None
        if starts_dropout:
            self._skip = length - 1
            self.dropped_frames += 1
            return None
        index = max(0, len(self._frames) - 1 - self.latency_frames)
        stamp, true_pos, true_quat = self._frames[index]
        pos = true_pos + self._bias_pos + noise_pos
        quat = quat_mul(noise_quat, quat_mul(self._bias_quat, true_quat))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        quat = np.where(quat[:, :1] < 0, -quat, quat)
        return PoseEstimate(stamp, pos, quat)
