"""Running mean / variance statistics: observation normalization and return scaling.

The statistics are saved with every checkpoint and frozen at evaluation and in the policy
node, so the policy sees observations scaled exactly as in training.
"""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    """Running mean and variance over a batch axis (Chan et al. parallel update), in float64."""

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4):
        self.mean = np.zeros(shape, dtype=np.float64)
        self.var = np.ones(shape, dtype=np.float64)
        self.count = float(epsilon)

    def update(self, batch: np.ndarray) -> None:
        """Fold a batch (B, *shape) into the statistics."""
        batch = np.asarray(batch, dtype=np.float64)
        batch_mean = batch.mean(axis=0)
        batch_var = batch.var(axis=0)
        batch_count = batch.shape[0]
        delta = batch_mean - self.mean
        total = self.count + batch_count
        self.mean = self.mean + delta * batch_count / total
        m2 = self.var * self.count + batch_var * batch_count + delta**2 * self.count * batch_count / total
        self.var = m2 / total
        self.count = total

    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays to save (mean, var, count)."""
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": np.array(self.count)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore from :meth:`state_dict`; the shape must match."""
        mean = np.asarray(state["mean"], dtype=np.float64)
        if mean.size != self.mean.size:
            raise ValueError(f"normalizer shape {mean.shape} does not match {self.mean.shape}")
        # (safetensors stores 0-d arrays as shape (1,): restore the configured shape.)
        self.mean = mean.reshape(self.mean.shape).copy()
        self.var = np.asarray(state["var"], dtype=np.float64).reshape(self.mean.shape).copy()
        self.count = float(np.asarray(state["count"]).reshape(-1)[0])


class ObservationNormalizer:
    """obs -> clip((obs - mean) / sqrt(var + eps), -clip, clip); updates only while ``training``."""

    def __init__(self, obs_dim: int, clip: float = 5.0, epsilon: float = 1e-8):
        self.stats = RunningMeanStd((obs_dim,))
        self.clip = float(clip)
        self.epsilon = float(epsilon)
        self.training = True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Normalize a batch (B, obs_dim); fold it into the statistics first when training."""
        if self.training:
            self.stats.update(obs)
        scaled = (obs - self.stats.mean) / np.sqrt(self.stats.var + self.epsilon)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict[str, np.ndarray]:
        return self.stats.state_dict()

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.stats.load_state_dict(state)


class ReturnScaler:
    """Divide rewards by the running std of the discounted return (as SB3's VecNormalize)."""

    def __init__(self, num_envs: int, gamma: float, epsilon: float = 1e-8):
        self.stats = RunningMeanStd(())
        self.returns = np.zeros(num_envs, dtype=np.float64)
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)

    def __call__(self, reward: np.ndarray, done: np.ndarray) -> np.ndarray:
        """Scale one step's rewards (N,) and advance the per-env discounted returns."""
        self.returns = self.returns * self.gamma + reward
        self.stats.update(self.returns)
        self.returns[done] = 0.0
        return (reward / np.sqrt(self.stats.var + self.epsilon)).astype(np.float32)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {**self.stats.state_dict(), "returns": self.returns.copy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.stats.load_state_dict(state)
        self.returns = np.asarray(state["returns"], dtype=np.float64).copy()
