"""Behaviour-cloning warm start (training.demos, training.imitation): deterministic successful demonstrations, BC, decay."""

import numpy as np
import pytest
import torch

from tog_policy.network import NetworkConfig
from training.config import PPOConfig, TrainConfig
from training.demos import DemoConfig, collect_demonstrations
from training.ppo import Trainer
from training.seeds import demonstration_seeds, evaluation_seeds, training_seeds, validation_seeds

torch.set_num_threads(1)

ENV = {"hand_action_mode": "vae", "stand_in_latent_dim": 2}
DEMOS = DemoConfig(source="scripted", episodes=3, num_envs=6, max_rounds=2, pretrain_updates=40, pretrain_batch=3,
                   critic_warmup_iterations=1, bc_decay_iterations=4, bc_batch=2)


@pytest.fixture(scope="module")
def demos():
    return collect_demonstrations(DEMOS, "grasp", ENV, seed=0, physics_threads=1)


def test_demonstrations_are_deterministic_successes(demos):
    from tog_sim.env import BatchedGraspEnv, EnvConfig
    from training.envs import make_env

    assert demos.episodes == 3 and demos.obs.shape[:2] == demos.actions.shape[:2] == (125, 3)
    assert np.abs(demos.actions).max() <= 1.0 and 0 < demos.success_rate <= 1
    again = collect_demonstrations(DEMOS, "grasp", ENV, seed=0, physics_threads=1)
    np.testing.assert_array_equal(again.obs, demos.obs)
    # replaying a kept episode's actions from its first observation's env reproduces a success
    env, _, _ = make_env("grasp", ENV, DEMOS.num_envs, 1)
    assert isinstance(env, BatchedGraspEnv) and isinstance(env.config, EnvConfig)
    env.auto_reset = False
    obs = env.reset(demonstration_seeds(0, DEMOS.num_envs))
    match = [i for i in range(DEMOS.num_envs) if np.array_equal(obs[i], demos.obs[0, 0])]
    assert match, "the first demonstration does not start from a demonstration seed"
    actions = np.zeros((DEMOS.num_envs, env.action_dim))
    for t in range(125):
        actions[match[0]] = demos.actions[t, 0]
        obs, _, _, _, info = env.step(actions)
    env.close()
    assert info["success"][match[0]]


def test_demonstration_seeds_are_disjoint_from_every_other_range():
    demo = set(demonstration_seeds(0, 1000)) | set(demonstration_seeds(3, 1000))
    for other in (training_seeds(0, 50_000), training_seeds(3, 50_000), validation_seeds(0, 1000),
                  evaluation_seeds(0, 1000)):
        assert not demo & set(other)


def test_behaviour_cloning_imitates_and_its_weight_decays(demos):
    cfg = TrainConfig(env_kind="grasp", env=ENV, num_envs=4, physics_threads=1, demos=DEMOS,
                      ppo=PPOConfig(horizon=8, num_minibatches=2),
                      network=NetworkConfig(rnn_hidden=32, input_mlp=(32,), mlp=(32,)))
    trainer = Trainer(cfg)
    imitation = trainer.imitation  # attached because demos.source is not none
    assert trainer.auxiliary_loss is None and trainer.critic_warmup_iterations == 0  # no data yet: plain PPO
    imitation.set_demonstrations(demos)
    assert trainer.auxiliary_loss is imitation and trainer.critic_warmup_iterations == 1
    stats = imitation.pretrain(log=lambda *_: None)
    assert stats["bc_pretrain_loss_last"] < 0.5 * stats["bc_pretrain_loss_first"], stats
    assert [DEMOS.bc_weight(i) for i in (1, 3, 5, 9)] == [1.0, 0.5, 0.0, 0.0]
    # the critic warm-up fits the value head only: the actor (and the shared trunk) stay as cloned
    actor = {k: v.clone() for k, v in trainer.model.state_dict().items() if not k.startswith("value.")}
    value = trainer.model.value.weight.clone()
    row = trainer.iterate()
    assert row["critic_warmup"] == 1.0 and row["bc_weight"] == 0.0
    assert all(torch.equal(v, trainer.model.state_dict()[k]) for k, v in actor.items())
    assert not torch.equal(value, trainer.model.value.weight)
    row = trainer.iterate()
    assert row["bc_weight"] == 1.0 and row["bc_loss"] > 0 and row["critic_warmup"] == 0.0
    trainer.env.close()


def test_scripted_demonstrations_need_the_grasp_env():
    with pytest.raises(ValueError, match="needs env_kind 'grasp'"):
        collect_demonstrations(DEMOS, "toy", {}, seed=0)


def test_scripted_offsets_replace_part_grasps_and_unknown_cells_are_refused():
    from tog_sim.scripted import PART_GRASPS

    cfg = DemoConfig(scripted_offsets={"hammer/handoff": (0.01, -0.02, -0.01)})
    grasp = cfg.part_grasps()[("hammer", "handoff")]
    assert (grasp.offset_along_fingers_m, grasp.offset_across_m, grasp.height_offset_m) == (0.01, -0.02, -0.01)
    assert grasp.final_posture_rad == PART_GRASPS[("hammer", "handoff")].final_posture_rad
    with pytest.raises(ValueError, match="unknown cell 'anvil/use'"):
        DemoConfig(scripted_offsets={"anvil/use": (0.0, 0.0, 0.0)}).part_grasps()


def test_dagger_round_labels_the_learners_states_with_the_expert():
    from training.demos import dagger_round

    cfg = DemoConfig(source="scripted", num_envs=2, max_rounds=1, dagger_envs=3)
    still = lambda obs: np.zeros((obs.shape[0], 8))  # noqa: E731  a learner that never moves
    obs, actions, success, per_cell = dagger_round(still, cfg, "grasp", ENV, seed=0, round_=0, physics_threads=1,
                                                   cell_weights=np.array([[0, 0], [1, 0], [0, 0]]))
    assert obs.shape[:2] == actions.shape[:2] == (125, 3) and success == 0.0
    assert per_cell["flashlight/use"] == 0.0 and per_cell["hammer/use"] is None  # only the weighted cell ran
    # the hand never moved, so the observed palm stays put while the expert keeps asking to approach
    assert np.abs(actions[:, :, :3]).max() > 0.5
    np.testing.assert_allclose(obs[-1, :, 30:33], obs[0, :, 30:33], atol=0.02)


def test_sweep_reports_a_choice_per_cell():
    from training.sweep_scripted import sweep

    out = sweep("grasp", ENV, [("flashlight", "use")], [0.0], [0.0], [-0.008], seeds=1, threads=1)
    assert set(out) == {"flashlight/use"} and out["flashlight/use"]["offsets"] == [0.0, 0.0, -0.008]
    assert out["flashlight/use"]["task_success"] == 1.0  # the shipped offset grasps (deterministic seed)
    high = sweep("grasp", ENV, [("flashlight", "use")], [0.0], [0.0], [0.06], seeds=1, threads=1)
    assert high["flashlight/use"]["task_success"] == 0.0  # closing 6 cm above the object grasps air


def _sweep_main(tmp_path, capsys, height: str, refine_below: str) -> tuple[dict, str]:
    import json

    import yaml

    from training.sweep_scripted import main

    config = tmp_path / "arm.yaml"
    config.write_text(yaml.safe_dump({"env_kind": "grasp", "env": ENV, "physics_threads": 1}))
    main(["--config", str(config), "--cells", "flashlight/use", "--along", "0", "--across", "0",
          "--height", height, "--seeds", "1", "--refine-below", refine_below])
    captured = capsys.readouterr()
    assert "scripted_offsets:" in captured.err and "flashlight/use: " in captured.err
    return json.loads(captured.out)["flashlight/use"], captured.err


def test_sweep_refines_a_failing_cell_on_the_wide_grid_and_keeps_the_better(tmp_path, capsys):
    """Offsets 6 cm too high score 0 (test above): the wide grid is swept and its better row kept."""
    from training.sweep_scripted import WIDE_ALONG_ACROSS, WIDE_HEIGHT

    row, err = _sweep_main(tmp_path, capsys, "0.06", "0.5")
    assert row["grid"] == "wide" and row["task_success"] > 0.0, row
    assert row["offsets"][0] in WIDE_ALONG_ACROSS and row["offsets"][1] in WIDE_ALONG_ACROSS
    assert row["offsets"][2] in WIDE_HEIGHT and "(wide grid)" in err


def test_sweep_leaves_a_cell_at_or_above_the_score_alone(tmp_path, capsys):
    row, err = _sweep_main(tmp_path, capsys, "-0.008", "0.5")  # scores 1.0: no wide sweep
    assert "grid" not in row and row["offsets"] == [0.0, 0.0, -0.008] and row["task_success"] == 1.0
    assert "(wide grid)" not in err


def test_train_counts_the_demonstration_and_dagger_episodes_as_env_steps(tmp_path):
    import json

    demos = DemoConfig(source="scripted", episodes=2, num_envs=4, max_rounds=1, pretrain_updates=2, pretrain_batch=2,
                       dagger_rounds=1, dagger_envs=2, dagger_updates=2, critic_warmup_iterations=1, bc_batch=2)
    cfg = TrainConfig(env_kind="grasp", env=ENV, num_envs=4, physics_threads=1, demos=demos, total_env_steps=751,
                      checkpoint_every=1, ppo=PPOConfig(horizon=4, num_minibatches=2),
                      network=NetworkConfig(rnn_hidden=8, input_mlp=(8,), mlp=(8,)))
    trainer = Trainer(cfg, tmp_path)
    trainer.train()
    stats = json.loads((tmp_path / "pretrain.json").read_text())
    assert stats["env_steps"] == 125 * (4 + 2) and len(stats["dagger_rounds"]) == 1
    assert trainer.env_steps == stats["env_steps"] + 4 * 4  # they count toward the budget; then one iteration


def test_dagger_keep_best_restores_the_best_measured_policy(tmp_path):
    import json

    demos = DemoConfig(source="scripted", episodes=2, num_envs=4, max_rounds=1, pretrain_updates=2, pretrain_batch=2,
                       dagger_rounds=2, dagger_envs=6, dagger_updates=3, dagger_keep_best=True,
                       critic_warmup_iterations=1, bc_batch=2)
    cfg = TrainConfig(env_kind="grasp", env=ENV, num_envs=4, physics_threads=1, demos=demos, total_env_steps=1,
                      ppo=PPOConfig(horizon=4, num_minibatches=2),
                      network=NetworkConfig(rnn_hidden=8, input_mlp=(8,), mlp=(8,)))
    trainer = Trainer(cfg, tmp_path)
    trainer.train()
    stats = json.loads((tmp_path / "pretrain.json").read_text())
    rounds = stats["dagger_rounds"]
    assert len(rounds) == 3 and rounds[-1]["measurement_only"]
    kept = stats["dagger_kept"]
    assert kept["balanced_success"] == max(r["balanced_success"] for r in rounds)
    assert rounds[kept["policy_of_round"]]["balanced_success"] == kept["balanced_success"]
    assert stats["env_steps"] == 125 * (4 + 3 * 6)


def test_human_closures_tries_the_box_points_nearest_the_human_postures(tmp_path, capsys):
    """--human-closures on one cell of a PCA d2 arm: candidates are distinct box points, listed
    closest to their human posture first, each with a task success over its seeds."""
    import json

    import yaml

    from training.sweep_scripted import main

    config = tmp_path / "arm.yaml"
    config.write_text(yaml.safe_dump({"env_kind": "grasp", "env": {**ENV, "hand_action_mode": "pca"},
                                      "physics_threads": 1}))
    main(["--config", str(config), "--cells", "light_bulb/handoff", "--human-closures", "3", "--seeds", "1"])
    row = json.loads(capsys.readouterr().out)["light_bulb/handoff"]
    assert row["human_postures"] > 0 and 3 <= row["distinct_nearest_points"] <= row["human_postures"]
    latents = [tuple(c["latent"]) for c in row["candidates"]]
    assert len(latents) == 3 == len(set(latents)) and all(max(map(abs, z)) <= 1.0 for z in latents)
    rmse = [c["rmse_to_human_rad"] for c in row["candidates"]]
    assert rmse == sorted(rmse) and rmse[0] > 0.0
    assert all(c["task_success"] in (0.0, 1.0) for c in row["candidates"])
    assert row["best_task_success"] == max(c["task_success"] for c in row["candidates"])
