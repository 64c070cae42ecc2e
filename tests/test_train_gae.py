"""GAE: the batched implementation equals a plain per-env loop and hand-computed values."""

import numpy as np
import torch

from training.ppo import compute_gae


def plain_gae(rewards, values, dones, next_value, gamma, lam):
    """Textbook GAE, one env and one step at a time, in Python floats."""
    horizon, num_envs = len(rewards), len(rewards[0])
    adv = [[0.0] * num_envs for _ in range(horizon)]
    for n in range(num_envs):
        running = 0.0
        for t in reversed(range(horizon)):
            following = next_value[n] if t == horizon - 1 else values[t + 1][n]
            nonterminal = 0.0 if dones[t][n] else 1.0
            delta = rewards[t][n] + gamma * following * nonterminal - values[t][n]
            running = delta + gamma * lam * nonterminal * running
            adv[t][n] = running
    return adv


def test_batched_gae_equals_plain_loop():
    rng = np.random.default_rng(3)
    horizon, num_envs = 17, 5
    rewards = rng.normal(size=(horizon, num_envs))
    values = rng.normal(size=(horizon, num_envs))
    dones = rng.random((horizon, num_envs)) < 0.15
    next_value = rng.normal(size=num_envs)
    adv, ret = compute_gae(torch.tensor(rewards), torch.tensor(values), torch.tensor(dones),
                           torch.tensor(next_value), 0.97, 0.9)
    expected = np.array(plain_gae(rewards.tolist(), values.tolist(), dones.tolist(), next_value.tolist(), 0.97, 0.9))
    np.testing.assert_allclose(adv.numpy(), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ret.numpy(), expected + values, rtol=1e-12, atol=1e-12)


def test_gae_hand_computed():
    # One env, 3 steps, gamma 0.5, lambda 0.5, episode ends after step 1 (index 1).
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [2.0]])
    dones = torch.tensor([[False], [True], [False]])
    next_value = torch.tensor([4.0])
    adv, ret = compute_gae(rewards, values, dones, next_value, 0.5, 0.5)
    # t=2: delta = 3 + 0.5*4 - 2 = 3;                     A2 = 3
    # t=1: delta = 2 + 0 - 1 = 1 (terminal);               A1 = 1
    # t=0: delta = 1 + 0.5*1.0 - 0.5 = 1; A0 = 1 + 0.25*A1 = 1.25
    np.testing.assert_allclose(adv[:, 0].numpy(), [1.25, 1.0, 3.0])
    np.testing.assert_allclose(ret[:, 0].numpy(), [1.75, 2.0, 5.0])


def test_lambda_one_gives_discounted_return_minus_value():
    rewards = torch.tensor([[1.0], [1.0], [1.0]])
    values = torch.zeros(3, 1)
    adv, _ = compute_gae(rewards, values, torch.zeros(3, 1, dtype=torch.bool), torch.tensor([10.0]), 0.9, 1.0)
    np.testing.assert_allclose(adv[0, 0].item(), 1 + 0.9 + 0.81 + 0.729 * 10, rtol=1e-6)
