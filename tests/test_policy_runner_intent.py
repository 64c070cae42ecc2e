"""PolicyRunner on the shipped checkpoint: a mid-episode intent switch (``--allow-intent-switch``)
changes what the policy is conditioned on and keeps its recurrent state; a new episode resets it."""

from __future__ import annotations

import numpy as np

from tog_policy.nodes.grasp_node import _load_decoder
from tog_policy.runner import PolicyRunner
from tog_policy.shipped import default_checkpoint_dir
from tog_sim.config import load_config
from tog_sim.constants import INTENTS
from tog_sim.env import EnvConfig

GRAPH_ENV = "package://tog_sim/config/env.yaml"


def test_set_intent_keeps_the_recurrent_state_and_new_episode_resets_it():
    config = load_config(EnvConfig, GRAPH_ENV)
    runner = PolicyRunner(config, default_checkpoint_dir(), _load_decoder(config))
    runner.new_episode(1, "hammer", "use")
    obs = np.zeros(runner.observer.obs_dim, dtype=np.float32)
    for _ in range(3):
        runner.policy.act(obs)
    assert not runner.policy._starts.any()  # mid-episode: the recurrent state carries on
    runner.set_intent("handoff")
    assert runner._inputs.intent_index[0] == INTENTS.index("handoff")
    assert not runner.policy._starts.any(), "an intent switch must not reset the recurrent state"
    runner.new_episode(2, "hammer", "use")
    assert runner.policy._starts.all()
