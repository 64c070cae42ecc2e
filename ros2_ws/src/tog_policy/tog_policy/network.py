"""The recurrent actor-critic: one network for every object and intent, ROS-free.

Layout (rl_games' "RNN before MLP", as in the paper's net):

    obs (normalized) -> input MLP (ELU) -> GRU/LSTM -> MLP (ELU) -> action mean  (Gaussian, state-free log std)
                                                                 -> value

By default actor and critic share the trunk (``critic: shared``). With ``critic: separate`` the
critic has a trunk of its own (input MLP, RNN, MLP, value head, same sizes as the actor's), so
value gradients never move the actor's features; with ``critic_inputs: privileged`` it reads the
observation concatenated with the env's privileged state (``env.privileged_observation()``),
which the actor never sees (asymmetric actor-critic). The policy node runs the actor alone
(:meth:`RecurrentActorCritic.act_sequence`, state :meth:`RecurrentActorCritic.initial_actor_state`).
The paper's net is an RNN of 768 units then an MLP
768-512-256 with ELU (``NetworkConfig(input_mlp=(), rnn_hidden=768, mlp=(768, 512, 256))``);
the default here is the small net that learned on 2 CPU cores (``shared/specs/compute_budget.md``:
Linear 256 -> GRU 128 -> Linear 128, about 10x the update throughput).

The recurrent state is one tensor of shape (rnn_layers, batch, state_size); for an LSTM it is
h and c concatenated on the last axis, so the trainer and the policy node handle GRU and LSTM
alike; with a separate critic the critic's state follows the actor's on the last axis (the
actor's part comes first, so the policy node keeps only that part). ``episode_starts`` (batch,) or (time, batch) zero the state before the step where a new
episode begins: in the rollout and in the BPTT replay alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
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
    init_log_std_by_action: dict[str, float] = field(default_factory=dict)
    """Initial log std per action group, by the env's action layout name (``{"synergy_latent":
    -1.0}``: the hand's exploration noise apart from the arm's); groups not named start at
    ``init_log_std``. Applied by the trainer, which knows the layout (``apply_init_log_std``)."""
    min_log_std: float = -5.0
    """Lower clamp of the log standard deviation."""
    max_log_std: float = 1.0
    """Upper clamp of the log standard deviation."""
    critic: Literal["shared", "separate"] = "shared"
    """shared: the value head sits on the actor's trunk; separate: the critic has its own trunk
    (input MLP, RNN and MLP of the same sizes as the actor's) and its own recurrent state."""
    critic_inputs: Literal["observation", "privileged"] = "observation"
    """What a separate critic reads: the (normalized) observation, or the observation concatenated
    with the env's (normalized) privileged state (``env.privileged_observation()``). Needs
    ``critic: separate``."""

    def __post_init__(self) -> None:
        if self.rnn_hidden <= 0 or self.rnn_layers <= 0:
            raise ValueError("rnn_hidden and rnn_layers must be positive")
        if any(h <= 0 for h in self.input_mlp + self.mlp):
            raise ValueError("MLP sizes must be positive")
        if self.min_log_std >= self.max_log_std:
            raise ValueError("min_log_std must be below max_log_std")
        if self.critic not in ("shared", "separate"):
            raise ValueError(f"network.critic must be 'shared' or 'separate', got {self.critic!r}")
        if self.critic_inputs not in ("observation", "privileged"):
            raise ValueError(f"network.critic_inputs must be 'observation' or 'privileged', got {self.critic_inputs!r}")
        if self.critic_inputs == "privileged" and self.critic != "separate":
            raise ValueError("network.critic_inputs: privileged needs network.critic: separate "
                             "(the shared trunk is the actor's, which must not see privileged state)")


def apply_init_log_std(model: nn.Module, config: NetworkConfig, action_layout) -> None:
    """Set ``model.log_std`` of each action group named in ``config.init_log_std_by_action``
    (``action_layout``: (name, slice) pairs); an unknown name is refused with the layout's names."""
    names = {name: sl for name, sl in action_layout}
    unknown = sorted(set(config.init_log_std_by_action) - set(names))
    if unknown:
        raise ValueError(f"network.init_log_std_by_action names {', '.join(unknown)}, not in this env's action "
                         f"layout; its groups: {', '.join(names)}")
    with torch.no_grad():
        for name, value in config.init_log_std_by_action.items():
            model.log_std[names[name]] = float(value)


_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def _mlp(in_dim: int, sizes: tuple[int, ...], activation: str) -> tuple[nn.Module, int]:
    layers: list[nn.Module] = []
    for size in sizes:
        layers += [nn.Linear(in_dim, size), _ACTIVATIONS[activation]()]
        in_dim = size
    return nn.Sequential(*layers), in_dim


def _rnn_call(rnn: nn.Module, config: NetworkConfig, x: torch.Tensor,
              state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """One or more RNN steps on x (T, B, F) from ``state``; returns outputs and the new state."""
    if torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16:
        return _rnn_call_bfloat16(rnn, config, x, state)
    if config.rnn_type == "gru":
        return rnn(x, state.contiguous())
    h, c = state.split(config.rnn_hidden, dim=-1)
    out, (h, c) = rnn(x, (h.contiguous(), c.contiguous()))
    return out, torch.cat([h, c], dim=-1)


def _rnn_call_bfloat16(rnn: nn.Module, config: NetworkConfig, x: torch.Tensor,
                       state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``_rnn_call`` in bfloat16 under CPU autocast, which leaves torch's RNNs in float32: the
    inputs, state and (differentiable) copies of the weights cast to bfloat16. Only the trainer's
    update autocasts (``TrainConfig.update_precision``); acting never does."""
    bf16 = torch.bfloat16
    weights = [w.to(bf16) for w in rnn._flat_weights]
    args = (weights, rnn.bias, rnn.num_layers, 0.0, rnn.training, False, False)
    x = x.to(bf16)
    if config.rnn_type == "gru":
        return torch._VF.gru(x, state.to(bf16).contiguous(), *args)
    h, c = state.to(bf16).split(config.rnn_hidden, dim=-1)
    out, h, c = torch._VF.lstm(x, (h.contiguous(), c.contiguous()), *args)
    return out, torch.cat([h, c], dim=-1)


def _masked_rnn(rnn: nn.Module, config: NetworkConfig, x: torch.Tensor, episode_starts: torch.Tensor,
                state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The RNN over a sequence x (T, B, F), zeroing each env's state before its episode starts."""
    keep = (~episode_starts).to(x.dtype)
    if x.shape[0] == 1:  # one step (acting): no cuts to look for (the graph's policy, ~50 us a step)
        return _rnn_call(rnn, config, x, state * keep[0].view(1, -1, 1))
    # Cut the sequence only at steps where some env starts an episode; between cuts one
    # fused RNN call (envs stepped in lockstep start together, so there are few cuts).
    cuts = [0] + [int(t) for t in torch.nonzero(episode_starts[1:].any(dim=1)).flatten() + 1]
    outs = []
    for start, stop in zip(cuts, cuts[1:] + [x.shape[0]]):
        o, state = _rnn_call(rnn, config, x[start:stop], state * keep[start].view(1, -1, 1))
        outs.append(o)
    return (outs[0] if len(outs) == 1 else torch.cat(outs, dim=0)), state


def _init_hidden(modules) -> None:
    for module in modules:
        if isinstance(module, nn.Linear):
            nn.init.orthogonal_(module.weight, gain=2**0.5)
            nn.init.zeros_(module.bias)


class _Trunk(nn.Module):
    """input MLP -> GRU/LSTM -> MLP, with episode-start masking of the recurrent state."""

    def __init__(self, in_dim: int, config: NetworkConfig):
        super().__init__()
        self.config = config
        self.input_mlp, rnn_in = _mlp(in_dim, config.input_mlp, config.activation)
        rnn_cls = nn.GRU if config.rnn_type == "gru" else nn.LSTM
        self.rnn = rnn_cls(rnn_in, config.rnn_hidden, num_layers=config.rnn_layers)
        self.mlp, self.out_dim = _mlp(config.rnn_hidden, config.mlp, config.activation)

    def forward(self, x: torch.Tensor, episode_starts: torch.Tensor,
                state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Features (T, B, out_dim) and the final state for inputs x (T, B, in_dim)."""
        out, state = _masked_rnn(self.rnn, self.config, self.input_mlp(x), episode_starts, state)
        return self.mlp(out), state


class Critic(nn.Module):
    """A separate critic: its own trunk and value head over the observation (+ privileged state)."""

    def __init__(self, in_dim: int, config: NetworkConfig):
        super().__init__()
        self.in_dim = in_dim
        self.trunk = _Trunk(in_dim, config)
        self.value = nn.Linear(self.trunk.out_dim, 1)
        _init_hidden(list(self.trunk.input_mlp) + list(self.trunk.mlp))
        nn.init.orthogonal_(self.value.weight, gain=1.0)
        nn.init.zeros_(self.value.bias)

    def forward(self, x: torch.Tensor, episode_starts: torch.Tensor,
                state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Value (T, B) and the final critic state."""
        features, state = self.trunk(x, episode_starts, state)
        return self.value(features).squeeze(-1), state


class RecurrentActorCritic(nn.Module):
    """Recurrent actor-critic with a diagonal Gaussian policy; shared trunk or a separate critic.

    ``privileged_dim`` is the width of the privileged input of a ``critic_inputs: privileged``
    critic (0 otherwise). ``with_critic=False`` builds the actor alone (the policy node): a
    separate critic's weights are then neither built nor loaded.
    """

    def __init__(self, obs_dim: int, action_dim: int, config: NetworkConfig = NetworkConfig(),
                 privileged_dim: int = 0, with_critic: bool = True):
        super().__init__()
        self.config = config
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.privileged_dim = int(privileged_dim)
        if config.critic_inputs == "privileged" and self.privileged_dim <= 0:
            raise ValueError("network.critic_inputs: privileged needs privileged_dim > 0 (the env's privileged_dim)")
        if config.critic_inputs != "privileged" and self.privileged_dim:
            raise ValueError(f"privileged_dim {privileged_dim} given, but network.critic_inputs is "
                             f"{config.critic_inputs!r}")
        self.input_mlp, rnn_in = _mlp(obs_dim, config.input_mlp, config.activation)
        rnn_cls = nn.GRU if config.rnn_type == "gru" else nn.LSTM
        self.rnn = rnn_cls(rnn_in, config.rnn_hidden, num_layers=config.rnn_layers)
        self.mlp, head_in = _mlp(config.rnn_hidden, config.mlp, config.activation)
        self.action_mean = nn.Linear(head_in, action_dim)
        if config.critic == "shared":
            self.value = nn.Linear(head_in, 1)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(config.init_log_std)))
        _init_hidden(list(self.input_mlp) + list(self.mlp))
        nn.init.orthogonal_(self.action_mean.weight, gain=0.01)
        nn.init.zeros_(self.action_mean.bias)
        if config.critic == "shared":
            nn.init.orthogonal_(self.value.weight, gain=1.0)
            nn.init.zeros_(self.value.bias)
        # Built after the actor, so a shared-critic net draws its initial weights exactly as before.
        self.critic: Critic | None = None
        if config.critic == "separate" and with_critic:
            self.critic = Critic(obs_dim + self.privileged_dim, config)

    @property
    def separate_critic(self) -> bool:
        """Whether the critic has a trunk of its own."""
        return self.config.critic == "separate"

    @property
    def actor_state_size(self) -> int:
        """Last-axis size of the actor's recurrent state (2 x hidden for an LSTM)."""
        return self.config.rnn_hidden * (2 if self.config.rnn_type == "lstm" else 1)

    @property
    def state_size(self) -> int:
        """Last-axis size of the whole recurrent state (actor, then a separate critic's)."""
        return self.actor_state_size * (2 if self.separate_critic else 1)

    def initial_state(self, batch_size: int) -> torch.Tensor:
        """Zero recurrent state for ``batch_size`` envs: (rnn_layers, batch, state_size)."""
        return torch.zeros(self.config.rnn_layers, batch_size, self.state_size)

    def initial_actor_state(self, batch_size: int) -> torch.Tensor:
        """Zero recurrent state of the actor alone (what the policy node carries)."""
        return torch.zeros(self.config.rnn_layers, batch_size, self.actor_state_size)

    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        """The weights the actor needs (everything but a separate critic's)."""
        return {k: v for k, v in self.state_dict().items() if not k.startswith("critic.")}

    def critic_parameters(self) -> list[nn.Parameter]:
        """The parameters the value loss alone should train: the value head, or the separate critic."""
        return list(self.critic.parameters() if self.separate_critic else self.value.parameters())

    def features_sequence(self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The actor trunk's output (T, B, features) over a sequence (``state``: the actor's part or all)."""
        return self._trunk(obs, episode_starts, state[..., : self.actor_state_size])[0]

    def act_sequence(self, obs: torch.Tensor, episode_starts: torch.Tensor,
                     actor_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor alone over a sequence: action mean (T, B, A) and the final actor state."""
        features, actor_state = self._trunk(obs, episode_starts, actor_state)
        return self.action_mean(features), actor_state

    def _critic_input(self, obs: torch.Tensor, privileged: torch.Tensor | None) -> torch.Tensor:
        if self.config.critic_inputs != "privileged":
            return obs
        if privileged is None:
            raise ValueError("this critic reads privileged inputs (critic_inputs: privileged); pass privileged=")
        return torch.cat([obs, privileged], dim=-1)

    def forward_sequence(
        self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor,
        privileged: torch.Tensor | None = None, detach_value_features: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Run the net over a sequence.

        obs (T, B, obs_dim) normalized; episode_starts (T, B) bool, True where a new episode
        begins at that step (the state is zeroed before it); state (layers, B, state_size) at
        the step before the sequence; privileged (T, B, privileged_dim) normalized, for a
        privileged critic. ``detach_value_features``: a shared value head gets the trunk's
        features detached (value gradients train the head only). Returns action mean (T, B, A),
        value (T, B) and the final state.
        """
        if not self.separate_critic:
            features, state = self._trunk(obs, episode_starts, state)
            value_in = features.detach() if detach_value_features else features
            return self.action_mean(features), self.value(value_in).squeeze(-1), state
        if self.critic is None:
            raise ValueError("this net was built without its critic (with_critic=False): use act_sequence")
        actor_state, critic_state = state.split(self.actor_state_size, dim=-1)
        mean, actor_state = self.act_sequence(obs, episode_starts, actor_state)
        value, critic_state = self.critic(self._critic_input(obs, privileged), episode_starts, critic_state)
        return mean, value, torch.cat([actor_state, critic_state], dim=-1)

    def value_sequence(self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor,
                       privileged: torch.Tensor | None = None) -> torch.Tensor:
        """Values (T, B) with gradients into :meth:`critic_parameters` only (the critic warm-up)."""
        if not self.separate_critic:
            with torch.no_grad():
                features = self.features_sequence(obs, episode_starts, state)
            return self.value(features).squeeze(-1)
        critic_state = state[..., self.actor_state_size:]
        return self.critic(self._critic_input(obs, privileged), episode_starts, critic_state)[0]

    def _trunk(self, obs: torch.Tensor, episode_starts: torch.Tensor,
               state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out, state = _masked_rnn(self.rnn, self.config, self.input_mlp(obs), episode_starts, state)
        return self.mlp(out), state

    def forward(
        self, obs: torch.Tensor, episode_starts: torch.Tensor, state: torch.Tensor,
        privileged: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step for a batch: obs (B, obs_dim), episode_starts (B,) -> mean (B, A), value (B,), state."""
        priv = None if privileged is None else privileged[None]
        mean, value, state = self.forward_sequence(obs[None], episode_starts[None], state, priv)
        return mean[0], value[0], state

    def act(self, obs: torch.Tensor, episode_starts: torch.Tensor,
            actor_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One actor step for a batch: obs (B, obs_dim) -> action mean (B, A) and the new actor state."""
        mean, actor_state = self.act_sequence(obs[None], episode_starts[None], actor_state)
        return mean[0], actor_state

    def action_std(self) -> torch.Tensor:
        """Standard deviation of the Gaussian (pre-squash units), shape (A,)."""
        return self.log_std.clamp(self.config.min_log_std, self.config.max_log_std).exp()

    def distribution(self, mean: torch.Tensor) -> torch.distributions.Normal:
        """The diagonal Gaussian over pre-squash actions for a given mean."""
        return torch.distributions.Normal(mean, self.action_std().expand_as(mean))


_FUNCTIONAL_ACTIVATIONS = {"elu": torch.nn.functional.elu, "relu": torch.nn.functional.relu, "tanh": torch.tanh}


class ActorStep:
    """One step of a model's actor with functional torch calls: bit for bit
    ``RecurrentActorCritic.act``, without the modules' per-call overhead.

    ``act`` runs the actor's modules (input MLP, RNN, MLP, mean head) through ``nn.Module.__call__``
    and the sequence wrappers: at the graph's batch size 1 that overhead was about half of the
    network's time (model.act 275 us against 136 us for the same kernels called alone).
    This calls the same kernels (``F.linear``, ``torch.gru`` / ``torch.lstm`` on the module's own
    flat weights, the same activation) in the same order, and zeroes a state only where an
    episode starts (a multiply by 1 is the identity, so skipping it elsewhere changes no bit).
    Holds references to the model's parameters, not copies: a later ``load_state_dict`` shows."""

    def __init__(self, model: RecurrentActorCritic):
        config = model.config
        self.config = config
        self._activation = _FUNCTIONAL_ACTIVATIONS[config.activation]
        self._input = [(m.weight, m.bias) for m in model.input_mlp if isinstance(m, nn.Linear)]
        self._mlp = [(m.weight, m.bias) for m in model.mlp if isinstance(m, nn.Linear)]
        self._head = (model.action_mean.weight, model.action_mean.bias)
        self._rnn = model.rnn
        self._lstm = config.rnn_type == "lstm"

    def __call__(self, obs: torch.Tensor, episode_starts: torch.Tensor,
                 actor_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """obs (B, obs_dim) normalized, episode_starts (B,) bool, actor_state (layers, B, size) ->
        action mean (B, A) and the new actor state (as ``RecurrentActorCritic.act``)."""
        linear, activation = torch.nn.functional.linear, self._activation
        x = obs[None]
        for weight, bias in self._input:
            x = activation(linear(x, weight, bias))
        if bool(episode_starts.any()):
            actor_state = actor_state * (~episode_starts).to(x.dtype).view(1, -1, 1)
        rnn, hidden = self._rnn, self.config.rnn_hidden
        if self._lstm:
            h, c = actor_state.split(hidden, dim=-1)
            x, h, c = torch.lstm(x, (h.contiguous(), c.contiguous()), rnn._flat_weights, rnn.bias,
                                   rnn.num_layers, 0.0, False, False, False)
            actor_state = torch.cat([h, c], dim=-1)
        else:
            x, actor_state = torch.gru(x, actor_state.contiguous(), rnn._flat_weights, rnn.bias, rnn.num_layers,
                                       0.0, False, False, False)
        for weight, bias in self._mlp:
            x = activation(linear(x, weight, bias))
        return linear(x, *self._head)[0], actor_state


def squash_action(raw: torch.Tensor | np.ndarray, mode: str) -> torch.Tensor | np.ndarray:
    """Map a pre-squash action into [-1, 1]: ``clip`` (CleanRL) or ``tanh``; works on numpy and torch."""
    if mode == "tanh":
        return raw.tanh() if isinstance(raw, torch.Tensor) else np.tanh(raw)
    if mode == "clip":
        return raw.clamp(-1.0, 1.0) if isinstance(raw, torch.Tensor) else raw.clip(-1.0, 1.0)
    raise ValueError(f"unknown action squash {mode!r}; valid: 'clip', 'tanh'")
