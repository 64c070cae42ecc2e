"""Recurrent state: zeroed at episode boundaries in the rollout and in the BPTT replay."""

import numpy as np
import pytest
import torch

from tog_policy.network import NetworkConfig, RecurrentActorCritic
from training.config import PPOConfig, TrainConfig
from training.ppo import Trainer

torch.set_num_threads(1)


@pytest.mark.parametrize("rnn_type", ["gru", "lstm"])
def test_episode_start_zeroes_state(rnn_type):
    torch.manual_seed(0)
    net = RecurrentActorCritic(6, 2, NetworkConfig(rnn_type=rnn_type, rnn_hidden=8, input_mlp=(16,), mlp=(8,)))
    obs = torch.randn(5, 3, 6)
    starts = torch.zeros(5, 3, dtype=torch.bool)
    starts[2, 1] = True  # env 1 starts a new episode at step 2
    state = torch.randn(1, 3, net.state_size)
    mean, value, _ = net.forward_sequence(obs, starts, state)
    # Env 1 from step 2 on equals a fresh run from a zero state.
    fresh_mean, fresh_value, _ = net.forward_sequence(obs[2:, 1:2], torch.zeros(3, 1, dtype=torch.bool),
                                                      net.initial_state(1))
    torch.testing.assert_close(mean[2:, 1:2], fresh_mean)
    torch.testing.assert_close(value[2:, 1:2], fresh_value)
    # Step by step (as in the rollout) equals the sequence call (as in the replay).
    s = state
    for t in range(5):
        m, v, s = net(obs[t], starts[t], s)
        torch.testing.assert_close(m, mean[t])
        torch.testing.assert_close(v, value[t])
    # Before the reset env 1 depends on the initial state; env 0 never resets.
    other = net.forward_sequence(obs, starts, torch.zeros_like(state))[0]
    assert not torch.allclose(other[:2, 1], mean[:2, 1])
    torch.testing.assert_close(other[2:, 1], mean[2:, 1])


def _trainer(bptt_length: int, rnn_type: str = "gru") -> Trainer:
    cfg = TrainConfig(env_kind="toy", env={"episode_steps": 5}, num_envs=8, total_env_steps=10_000,
                      ppo=PPOConfig(horizon=12, bptt_length=bptt_length, num_minibatches=2),
                      network=NetworkConfig(rnn_type=rnn_type, rnn_hidden=16, input_mlp=(16,), mlp=(16,)))
    return Trainer(cfg)


@pytest.mark.parametrize("bptt_length,rnn_type", [(0, "gru"), (4, "gru"), (6, "lstm")])
def test_bptt_replay_matches_rollout(bptt_length, rnn_type):
    trainer = _trainer(bptt_length, rnn_type)
    trainer.iterate()  # so the next rollout starts from a non-zero carried state
    trainer.collect()
    assert trainer.storage.episode_starts[1:].any(), "the rollout must cross episode boundaries"
    assert trainer.storage.states[0].abs().sum() > 0
    mb = trainer.minibatch(np.arange(8))
    with torch.no_grad():
        mean, value, _ = trainer.model.forward_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"])
        log_prob = torch.distributions.Normal(mean, trainer.model.action_std()).log_prob(mb["raw_actions"]).sum(-1)
    torch.testing.assert_close(log_prob, mb["log_probs"], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(value, mb["values"], atol=1e-5, rtol=1e-5)
    # Ignoring the episode starts in the replay breaks the match: the masks matter.
    with torch.no_grad():
        wrong, _, _ = trainer.model.forward_sequence(mb["obs"], torch.zeros_like(mb["episode_starts"]),
                                                     mb["initial_state"])
    assert not torch.allclose(wrong, mean, atol=1e-4)


def test_staggered_starts_put_the_envs_out_of_phase_and_keep_time_limits():
    base = {"env_kind": "toy", "env": {"episode_steps": 20}, "num_envs": 16,
            "ppo": {"horizon": 8, "num_minibatches": 2}, "network": {"rnn_hidden": 16, "input_mlp": [16], "mlp": [16]}}
    flat = Trainer(TrainConfig(**{**base, "ppo": PPOConfig(horizon=8, num_minibatches=2),
                                  "network": NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,))}))
    assert (flat.env.episode_step == 0).all()
    trainer = Trainer(TrainConfig(**{**base, "stagger_episode_starts": True, "ppo": PPOConfig(horizon=8, num_minibatches=2),
                                     "network": NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,))}))
    start = trainer.env.episode_step.copy()
    assert len(np.unique(start)) > 4 and start.min() >= 0 and start.max() < 20
    trainer.collect()
    # every env ends its first episode at the time limit, i.e. after 20 - start steps
    np.testing.assert_array_equal(trainer.env.episode_step, (start + 8) % 20)


@pytest.mark.parametrize("rnn_type,activation,layers", [("gru", "elu", 1), ("lstm", "tanh", 2), ("gru", "relu", 2)])
@pytest.mark.parametrize("batch", [1, 5])
def test_functional_actor_step_is_act_bit_for_bit(rnn_type, activation, layers, batch):
    """ActorStep (the policy's fast path) gives model.act's mean and state to the bit, over an
    episode with starts at the first step and mid-way for some envs; a sign that it would not
    be is any change of kernel or order, which the equality catches."""
    from tog_policy.network import ActorStep

    torch.manual_seed(1)
    cfg = NetworkConfig(rnn_type=rnn_type, rnn_hidden=16, rnn_layers=layers, input_mlp=(32, 24), mlp=(16,),
                        activation=activation, critic="separate")
    net = RecurrentActorCritic(7, 3, cfg, with_critic=False).eval()
    step = ActorStep(net)
    state_a = state_b = torch.randn(layers, batch, net.actor_state_size)
    with torch.inference_mode():
        for t in range(12):
            obs = torch.randn(batch, 7)
            starts = torch.zeros(batch, dtype=torch.bool)
            if t == 0 or t == 6:
                starts[:: 2 if t == 6 else 1] = True
            mean_a, state_a = net.act(obs, starts, state_a)
            mean_b, state_b = step(obs, starts, state_b)
            assert torch.equal(mean_a, mean_b), t
            assert torch.equal(state_a, state_b), t


def test_shipped_policy_acts_as_its_model_bit_for_bit():
    """Policy.act (ActorStep inside) equals the module path on the shipped checkpoint."""
    from tog_policy.network import squash_action
    from tog_policy.nodes.grasp_node import _default_checkpoint
    from tog_policy.policy import Policy

    policy = Policy.load(_default_checkpoint())
    model, rng = policy.model, np.random.default_rng(0)
    state, starts = model.initial_actor_state(1), torch.ones(1, dtype=torch.bool)
    with torch.inference_mode():
        for _ in range(20):
            obs = rng.normal(size=(1, policy.obs_dim)).astype(np.float32)
            mean, state = model.act(torch.from_numpy(policy.normalizer(obs)), starts, state)
            starts[:] = False
            expected = squash_action(mean, policy.checkpoint.action_squash).numpy()
            np.testing.assert_array_equal(policy.act(obs), expected)


def test_an_uncommitted_act_changes_nothing_until_committed():
    """act(commit=False) (the graph's act ahead of a step's status) leaves the policy as it was:
    acting again gives the same action; commit() then makes it count exactly as a committed act;
    a reset drops it; commit without one, and a stochastic uncommitted act, are refused."""
    from tog_policy.nodes.grasp_node import _default_checkpoint
    from tog_policy.policy import Policy

    ahead, plain = Policy.load(_default_checkpoint()), Policy.load(_default_checkpoint())
    rng = np.random.default_rng(3)
    observations = rng.normal(size=(6, ahead.obs_dim)).astype(np.float32)
    for obs in observations:
        first = ahead.act(obs, commit=False)
        np.testing.assert_array_equal(ahead.act(obs, commit=False), first)  # nothing moved
        ahead.commit()
        np.testing.assert_array_equal(first, plain.act(obs))
    # a different next step shows the committed state mattered (the comparison can fail)
    assert not np.array_equal(ahead.act(observations[0], commit=False), Policy.load(_default_checkpoint()).act(
        observations[0]))
    ahead.reset()
    with pytest.raises(RuntimeError, match="nothing to commit"):
        ahead.commit()
    with pytest.raises(ValueError, match="deterministic only"):
        ahead.act(observations[0], deterministic=False, commit=False)
