"""Runtime policy: a loaded checkpoint with its frozen normalizer and the recurrent state.

The policy node and the evaluation harness use the same class, so the graph sees the policy
exactly as the evaluation measured it::

    policy = Policy.load("policies/default", expected_fingerprint=env_fingerprint)
    policy.reset()                          # new episode (all envs)
    action = policy.act(obs)                # obs (obs_dim,) or (B, obs_dim) -> action in [-1, 1]
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tog_policy.checkpoint import Checkpoint, Layout, check_fingerprint, layout_to_json, load_checkpoint
from tog_policy.network import ActorStep, squash_action


class Policy:
    """Deterministic-by-default recurrent policy over a batch of envs (batch 1 for the ROS node)."""

    def __init__(self, checkpoint: Checkpoint, batch_size: int = 1, seed: int = 0, torch_threads: int | None = None):
        """``torch_threads``: torch's intra-op threads, set in every thread that calls :meth:`act`
        (None: leave torch's setting). A ``torch.set_num_threads`` of the main thread does not hold
        in a node's spin thread: acting there started a worker thread that spun on after each act
        (shipped policy, acts 4 ms apart as in the graph's lockstep: 5.1-5.3 CPU ms per act, against
        0.5-0.8 with the setting made in that thread)."""
        self.checkpoint = checkpoint
        self.torch_threads = torch_threads
        self._threads_set = threading.local()
        self.model = checkpoint.model.eval()
        self._actor = ActorStep(self.model)  # model.act bit for bit, without the modules' overhead
        self.normalizer = checkpoint.normalizer
        self.normalizer.training = False
        self.batch_size = int(batch_size)
        self._generator = torch.Generator().manual_seed(int(seed))
        self._state = self.model.initial_actor_state(self.batch_size)  # the actor's only: no critic runs here
        self._starts = torch.ones(self.batch_size, dtype=torch.bool)
        self._pending: torch.Tensor | None = None  # the state after an act(..., commit=False)

    @classmethod
    def load(cls, path: str | Path, batch_size: int = 1, expected_fingerprint: dict[str, Any] | None = None,
             seed: int = 0, torch_threads: int | None = None) -> Policy:
        """Load a checkpoint directory's actor; refuses a fingerprint mismatch (naming the field) when one is given."""
        return cls(load_checkpoint(path, expected_fingerprint, with_critic=False), batch_size=batch_size, seed=seed,
                   torch_threads=torch_threads)

    @property
    def obs_dim(self) -> int:
        return self.model.obs_dim

    @property
    def action_dim(self) -> int:
        return self.model.action_dim

    @property
    def observation_layout(self) -> Layout:
        return self.checkpoint.observation_layout

    @property
    def action_layout(self) -> Layout:
        return self.checkpoint.action_layout

    @property
    def fingerprint(self) -> dict[str, Any]:
        return self.checkpoint.fingerprint

    def check_layout(self, observation_layout: Layout, action_layout: Layout) -> None:
        """Refuse (FingerprintMismatch naming the layout) a running graph whose layouts differ from the checkpoint's."""
        check_fingerprint(
            {"observation_layout": layout_to_json(self.observation_layout),
             "action_layout": layout_to_json(self.action_layout)},
            {"observation_layout": layout_to_json(observation_layout), "action_layout": layout_to_json(action_layout)},
        )

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start a new episode for the envs in ``mask`` (bool (B,)); all envs when None."""
        self._pending = None
        if mask is None:
            self._starts[:] = True
        else:
            mask = np.asarray(mask, dtype=bool).reshape(self.batch_size)
            self._starts |= torch.from_numpy(mask)

    @torch.inference_mode()
    def act(self, obs: np.ndarray, deterministic: bool = True, commit: bool = True) -> np.ndarray:
        """Action in [-1, 1] for raw observations (obs_dim,) or (B, obs_dim); advances the recurrent state.

        ``commit=False`` (deterministic only) leaves the policy as it was: the state this act would
        advance to waits for ``commit()``, and a later act or reset drops it. The graph's policy
        node acts so on a step's joint and object states before the step's status confirms the
        step is to be answered."""
        if not commit and not deterministic:
            raise ValueError("act(commit=False) is deterministic only: a stochastic act draws noise, which commits")
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.shape != (self.batch_size, self.obs_dim):
            raise ValueError(f"expected observations of shape ({self.batch_size}, {self.obs_dim}) "
                             f"(batch_size, obs_dim), got {obs.shape}")
        if not np.isfinite(batch).all():
            raise ValueError("observation contains NaN or inf; refusing to act on it")
        if self.torch_threads is not None and not getattr(self._threads_set, "done", False):
            torch.set_num_threads(self.torch_threads)
            self._threads_set.done = True
        x = torch.from_numpy(self.normalizer(batch))
        mean, state = self._actor(x, self._starts, self._state)
        if commit:
            self._state, self._pending = state, None
            self._starts[:] = False
        else:
            self._pending = state
        if deterministic:
            raw = mean
        else:
            raw = mean + self.model.action_std() * torch.randn(mean.shape, generator=self._generator)
        action = squash_action(raw, self.checkpoint.action_squash).numpy()
        return action[0] if single else action

    def commit(self) -> None:
        """Make the last ``act(..., commit=False)`` count, as if it had committed."""
        if self._pending is None:
            raise RuntimeError("nothing to commit: act(obs, commit=False) first (a reset or act since drops it)")
        self._state, self._pending = self._pending, None
        self._starts[:] = False
