"""The recurrent actor-critic: one network for every object and intent, ROS-free.

Layout (rl_games' "RNN before MLP", as in the paper's net):

    obs (normalized) -> input MLP (ELU) -> GRU/LSTM -> MLP (ELU) -> action mean  (Gaussian, state-free log std)
                                                                 -> value

Actor and critic share the trunk. The paper's net is an RNN of 768 units then an MLP
768-512-256 with ELU (``NetworkConfig(input_mlp=(), rnn_hidden=768, mlp=(768, 512, 256))``);
the default here is the small net that learned on 2 CPU cores (``shared/specs/compute_budget.md``:
Linear 256 -> GRU 128 -> Linear 128, about 10x the update throughput).

The recurrent state is one tensor of shape (rnn_layers, batch, state_size); for an LSTM it is
h and c concatenated on the last axis, so the trainer and the policy node handle GRU and LSTM
alike. ``episode_starts`` (batch,) or (time, batch) zero the state before the step where a new
episode begins: in the rollout and in the BPTT replay alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class NetworkConfig:
    """Configuration of :class:`RecurrentActorCritic`."""

    rnn_type: Literal["gru", "lstm"] = "gru"
    """Recurrent cell type."""
    rnn_hidden: int = 128
    """Units of the recurrent layer (the paper: 768)."""
    rnn_layers: int = 1
    """Stacked recurrent layers (the paper: 1)."""
    input_mlp: tuple[int, ...] = (256,)
    """Hidden sizes of the MLP between the observation and the RNN (empty: obs straight into the RNN)."""
    mlp: tuple[int, ...] = (128,)
    """Hidden sizes of the MLP after the RNN (the paper: 768, 512, 256)."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Activation of every MLP layer (the paper: ELU)."""
    init_log_std: float = -0.5
    """Initial log standard deviation of the Gaussian action distribution (pre-squash units)."""
    min_log_std: float = -5.0
    """Lower clamp of the log standard deviation."""
    max_log_std: float = 1.0
    """Upper clamp of the log standard deviation."""

    def __post_init__(self) -> None:
        if self.rnn_hidden <= 0 or self.rnn_layers <= 0:
            raise ValueError("rnn_hidden and rnn_layers must be positive")
        if any(h <= 0 for h in self.input_mlp + self.mlp):
            raise ValueError("MLP sizes must be positive")
        if self.min_log_std >= self.max_log_std:
            raise ValueError("min_log_std must be below max_log_std")


_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def _mlp(in_dim: int, sizes: tuple[int, ...], activation: str) -> tuple[nn.Module, int]:
    layers: list[nn.Module] = []
    for size in sizes:
        layers += [nn.Linear(in_dim, size), _ACTIVATIONS[activation]()]
        in_dim = size
    return nn.Sequential(*layers), in_dim


class RecurrentActorCritic(nn.Module):
    """Shared-trunk recurrent actor-critic with a diagonal Gaussian policy."""

    def __init__(self, obs_dim: int, action_dim: int, config: NetworkConfig = NetworkConfig()):
        super().__init__()
        self.config = config
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.input_mlp, rnn_in = _mlp(obs_dim, config.input_mlp, config.activation)
        rnn_cls = nn.GRU if config.rnn_type == "gru" else nn.LSTM
        self.rnn = rnn_cls(rnn_in, config.rnn_hidden, num_layers=config.rnn_layers)
        self.mlp, head_in = _mlp(config.rnn_hidden, config.mlp, config.activation)
        self.action_mean = nn.Linear(head_in, action_dim)
        self.value = nn.Linear(head_in, 1)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(config.init_log_std)))
        for module in list(self.input_mlp) + list(self.mlp):
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, gain=2**0.5)
                nn.init.zeros_(module.bias)
        nn.init.orthogonal_(self.action_mean.weight, gain=0.01)
        nn.init.zeros_(self.action_mean.bias)
        nn.init.orthogonal_(self.value.weight, gain=1.0)
        nn.init.zeros_(self.value.bias)

    @property
    def state_size(self) -> int:
        """Last-axis size of the recurrent state tensor (2 x hidden for an LSTM)."""
        return self.config.rnn_hidden * (2 if self.config.rnn_type == "lstm" else 1)

    def initial_state(self, batch_size: int) -> torch.Tensor:
        """Zero recurrent state for ``batch_size`` envs: (rnn_layers, batch, state_size)."""
        return torch.zeros(self.config.rnn_layers, batch_size, self.state_size)

    def _rnn_step(self, x: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One or more RNN steps on x (T, B, F) from ``state``; returns outputs and the new state."""
        if self.config.rnn_type == "gru":
            return self.rnn(x, state.contiguous())
        h, c = state.split(self.config.rnn_hidden, dim=-1)
        out, (h, c) = self.rnn(x, (h.contiguous(), c.contiguous()))
        return out, torch.cat([h, c], dim=-1)

    def features_sequence(self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The trunk's output (T, B, features) over a sequence, the input of both heads."""
        return self._trunk(obs, episode_starts, state)[0]

    def forward_sequence(
        self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Run the net over a sequence.

        obs (T, B, obs_dim) normalized; episode_starts (T, B) bool, True where a new episode
        begins at that step (the state is zeroed before it); state (layers, B, state_size) at
        the step before the sequence. Returns action mean (T, B, A), value (T, B) and the
        final state.
        """
        features, state = self._trunk(obs, episode_starts, state)
        return self.action_mean(features), self.value(features).squeeze(-1), state

    def _trunk(self, obs: torch.Tensor, episode_starts: torch.Tensor,
               state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.input_mlp(obs)
        keep = (~episode_starts).to(x.dtype)
        # Cut the sequence only at steps where some env starts an episode; between cuts one
        # fused RNN call (envs stepped in lockstep start together, so there are few cuts).
        cuts = [0] + [int(t) for t in torch.nonzero(episode_starts[1:].any(dim=1)).flatten() + 1]
        outs = []
        for start, stop in zip(cuts, cuts[1:] + [x.shape[0]]):
            o, state = self._rnn_step(x[start:stop], state * keep[start].view(1, -1, 1))
            outs.append(o)
        out = outs[0] if len(outs) == 1 else torch.cat(outs, dim=0)
        return self.mlp(out), state

    def forward(
        self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step for a batch: obs (B, obs_dim), episode_starts (B,) -> mean (B, A), value (B,), state."""
        mean, value, state = self.forward_sequence(obs[None], episode_starts[None], state)
        return mean[0], value[0], state

    def action_std(self) -> torch.Tensor:
        """Standard deviation of the Gaussian (pre-squash units), shape (A,)."""
        return self.log_std.clamp(self.config.min_log_std, self.config.max_log_std).exp()

    def distribution(self, mean: torch.Tensor) -> torch.distributions.Normal:
        """The diagonal Gaussian over pre-squash actions for a given mean."""
        return torch.distributions.Normal(mean, self.action_std().expand_as(mean))


def squash_action(raw: torch.Tensor | np.ndarray, mode: str) -> torch.Tensor | np.ndarray:
    """Map a pre-squash action into [-1, 1]: ``clip`` (CleanRL) or ``tanh``; works on numpy and torch."""
    if mode == "tanh":
        return raw.tanh() if isinstance(raw, torch.Tensor) else np.tanh(raw)
    if mode == "clip":
        return raw.clamp(-1.0, 1.0) if isinstance(raw, torch.Tensor) else raw.clip(-1.0, 1.0)
    raise ValueError(f"unknown action squash {mode!r}; valid: 'clip', 'tanh'")
