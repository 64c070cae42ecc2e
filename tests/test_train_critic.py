"""The optional separate critic (own trunk, optionally privileged inputs): training, exact resume,
and a policy checkpoint whose actor runs without it."""

import numpy as np
import pytest
import torch

from tog_policy.network import NetworkConfig, RecurrentActorCritic
from tog_policy.policy import Policy
from tog_sim.config import ConfigError
from training.config import PPOConfig, TrainConfig, load_train_config
from training.ppo import Trainer
from training.toy_env import ToyGraspEnv

torch.set_num_threads(1)

NET = dict(rnn_hidden=16, input_mlp=(16,), mlp=(16,))
PRIVILEGED = TrainConfig(env_kind="toy", env={"episode_steps": 7}, num_envs=8, total_env_steps=8 * 8 * 4,
                         checkpoint_every=2, keep_checkpoints=5,
                         ppo=PPOConfig(horizon=8, num_minibatches=2, bptt_length=4),
                         network=NetworkConfig(critic="separate", critic_inputs="privileged", **NET))


def test_network_config_refuses_a_privileged_shared_critic():
    with pytest.raises(ValueError, match="needs network.critic: separate"):
        NetworkConfig(critic_inputs="privileged")
    with pytest.raises(ValueError, match="privileged_dim > 0"):
        RecurrentActorCritic(6, 2, NetworkConfig(critic="separate", critic_inputs="privileged"))


def test_default_is_the_shared_net_checkpoints_were_saved_with():
    shared = RecurrentActorCritic(6, 2, NetworkConfig(**NET))
    assert sorted(shared.state_dict()) == sorted([
        "input_mlp.0.weight", "input_mlp.0.bias", "rnn.weight_ih_l0", "rnn.weight_hh_l0", "rnn.bias_ih_l0",
        "rnn.bias_hh_l0", "mlp.0.weight", "mlp.0.bias", "action_mean.weight", "action_mean.bias",
        "value.weight", "value.bias", "log_std"])
    separate = RecurrentActorCritic(6, 2, NetworkConfig(critic="separate", **NET))
    assert "value.weight" not in separate.state_dict()
    assert set(separate.actor_state_dict()) == set(shared.state_dict()) - {"value.weight", "value.bias"}


@pytest.mark.parametrize("inputs", ["observation", "privileged"])
def test_separate_critic_gradients_never_reach_the_actor(inputs):
    net = RecurrentActorCritic(6, 2, NetworkConfig(critic="separate", critic_inputs=inputs, **NET),
                               privileged_dim=3 if inputs == "privileged" else 0)
    obs, starts = torch.randn(5, 4, 6), torch.zeros(5, 4, dtype=torch.bool)
    privileged = torch.randn(5, 4, 3) if inputs == "privileged" else None
    mean, value, state = net.forward_sequence(obs, starts, net.initial_state(4), privileged)
    assert state.shape == (1, 4, 32)
    value.sum().backward()
    critic = {id(p) for p in net.critic_parameters()}
    for name, p in net.named_parameters():
        if id(p) in critic:
            assert p.grad is not None and p.grad.abs().sum() > 0, name
        else:
            assert p.grad is None, name
    if privileged is not None:  # the critic reads the privileged state; the actor does not
        other = net.forward_sequence(obs, starts, net.initial_state(4), privileged + 1.0)
        torch.testing.assert_close(other[0], mean)
        assert not torch.allclose(other[1], value)


def test_privileged_critic_trains_and_resumes_bit_identically(tmp_path):
    straight = Trainer(PRIVILEGED, tmp_path / "a")
    straight.train()
    assert straight.privileged_dim == ToyGraspEnv.privileged_dim
    raw = straight.env.privileged_observation()
    np.testing.assert_array_equal(straight.privileged, raw)  # aligned with the current observation
    assert straight.privileged_normalizer.stats.count > 8 * 8 * 4  # its own running statistics
    assert straight.storage.privileged.abs().sum() > 0

    interrupted = Trainer(PRIVILEGED, tmp_path / "b")
    interrupted.train(max_iterations=3)
    resumed = Trainer(PRIVILEGED, tmp_path / "b")
    resumed.load(tmp_path / "b" / "checkpoints" / "iter_000002")
    resumed.train()
    for key, value in straight.model.state_dict().items():
        assert torch.equal(value, resumed.model.state_dict()[key]), key
    np.testing.assert_array_equal(straight.privileged_normalizer.stats.mean, resumed.privileged_normalizer.stats.mean)
    np.testing.assert_array_equal(straight.privileged, resumed.privileged)


def test_policy_checkpoint_runs_the_actor_without_the_critic(tmp_path):
    trainer = Trainer(PRIVILEGED, tmp_path)
    trainer.train(max_iterations=2)
    path = tmp_path / "checkpoints" / "iter_000002"
    policy = Policy.load(path, batch_size=8, expected_fingerprint=trainer.fingerprint)
    assert policy.model.critic is None  # the policy node never builds the critic
    assert policy._state.shape[-1] == policy.model.actor_state_size
    in_memory = Policy(trainer.policy_checkpoint(), batch_size=8)
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs = rng.normal(size=(8, trainer.env.obs_dim)).astype(np.float32)
        np.testing.assert_array_equal(policy.act(obs), in_memory.act(obs))
    from tog_policy.checkpoint import load_checkpoint

    full = load_checkpoint(path)  # the trainer's view: the critic is there too
    assert full.model.critic is not None and full.meta["privileged_dim"] == ToyGraspEnv.privileged_dim


def test_privileged_inputs_need_an_env_that_has_them(monkeypatch):
    monkeypatch.delattr(ToyGraspEnv, "privileged_dim")
    monkeypatch.delattr(ToyGraspEnv, "privileged_observation")
    with pytest.raises(ConfigError, match="privileged_dim and privileged_observation"):
        Trainer(PRIVILEGED)


def test_separate_critic_warmup_trains_the_critic_only():
    cfg = TrainConfig(env_kind="toy", env={"episode_steps": 7}, num_envs=8, ppo=PPOConfig(horizon=8, num_minibatches=2),
                      network=NetworkConfig(critic="separate", **NET))
    trainer = Trainer(cfg)
    trainer.critic_warmup_iterations = 1
    actor = {k: v.clone() for k, v in trainer.model.actor_state_dict().items()}
    critic = {k: v.clone() for k, v in trainer.model.state_dict().items() if k.startswith("critic.")}
    row = trainer.iterate()
    assert row["critic_warmup"] == 1.0
    assert all(torch.equal(v, trainer.model.state_dict()[k]) for k, v in actor.items())
    assert any(not torch.equal(v, trainer.model.state_dict()[k]) for k, v in critic.items())


@pytest.mark.parametrize("clip_value_loss", [False, True])
def test_the_side_by_side_update_is_bit_for_bit_the_one_thread_update(clip_value_loss):
    """update_torch_threads: 2 with a separate critic runs the critic's pass on a second thread;
    the weights, the optimizer and every figure of the row equal the one-thread update's."""
    import dataclasses

    config = dataclasses.replace(PRIVILEGED, ppo=dataclasses.replace(PRIVILEGED.ppo, clip_value_loss=clip_value_loss))
    one = Trainer(config)
    two = Trainer(dataclasses.replace(config, update_torch_threads=2))
    assert two.side_by_side and not one.side_by_side
    timings = {"wall_time_s", "env_steps_per_s", "update_s", "iteration_s", "physics_s", "forward_s"}
    for _ in range(3):
        first, second = one.iterate(), two.iterate()
        assert first.keys() == second.keys()
        for key in first.keys() - timings:
            np.testing.assert_array_equal(first[key], second[key], err_msg=key)
    for key, value in one.model.state_dict().items():
        assert torch.equal(value, two.model.state_dict()[key]), key
    adam = one.optimizer.state_dict()["state"], two.optimizer.state_dict()["state"]
    for k, state in adam[0].items():
        for name, value in state.items():
            assert torch.equal(value, adam[1][k][name]), (k, name)
    assert torch.get_num_threads() == 1  # the collection's threads are back


@pytest.mark.parametrize("threads", [1, 2])
def test_a_bfloat16_update_runs_its_matrix_products_in_bfloat16_on_each_thread_and_tracks_float32(threads):
    """update_precision: bfloat16 autocasts the update's forward passes, the critic's on its own
    thread too (autocast is per thread): the linear layers and the GRU run in bfloat16 there (the rollout's
    acting stays float32), the weights and Adam's state stay float32, and one iteration moves the weights
    as float32's does within bfloat16's rounding."""
    import dataclasses

    config = dataclasses.replace(PRIVILEGED, update_torch_threads=threads)
    exact, half = Trainer(config), Trainer(dataclasses.replace(config, update_precision="bfloat16"))
    half.model.load_state_dict(exact.model.state_dict())
    seen = {"actor": set(), "critic": set()}

    def spy(part):
        def hook(module, args, output):
            seen[part].add(output.dtype)
        return hook
    half.model.input_mlp[0].register_forward_hook(spy("actor"))
    half.model.critic.trunk.input_mlp[0].register_forward_hook(spy("critic"))
    half.model.mlp[0].register_forward_hook(spy("actor"))  # its input is the GRU's output
    half.model.critic.trunk.mlp[0].register_forward_hook(spy("critic"))
    start = {k: v.clone() for k, v in exact.model.state_dict().items()}
    exact.iterate(), half.iterate()
    # float32 while acting (the rollout), bfloat16 in the update
    assert seen == {"actor": {torch.float32, torch.bfloat16}, "critic": {torch.float32, torch.bfloat16}}
    assert all(v.dtype == torch.float32 for v in half.model.state_dict().values())
    assert all(s.dtype == torch.float32 for st in half.optimizer.state_dict()["state"].values()
               for s in st.values() if torch.is_tensor(s) and s.is_floating_point())
    for key, before in start.items():
        step_exact = exact.model.state_dict()[key] - before
        step_half = half.model.state_dict()[key] - before
        if step_exact.abs().max() > 0:
            cos = torch.nn.functional.cosine_similarity(step_exact.flatten(), step_half.flatten(), dim=0)
            assert cos > 0.9, (key, float(cos))
    with pytest.raises(ConfigError, match="update_precision"):
        load_train_config({"update_precision": "float16"})
