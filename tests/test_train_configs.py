"""Every committed training config loads; unknown keys are rejected with the valid ones listed."""

import dataclasses
from pathlib import Path

import pytest

from tog_sim.config import ConfigError, load_config, to_dict
from training.config import TrainConfig, load_train_config

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "training" / "configs").rglob("*.yaml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_committed_config_loads(path):
    cfg = load_train_config(path)
    assert cfg.num_envs % cfg.ppo.num_minibatches == 0
    if cfg.env_kind == "toy":
        from training.toy_env import ToyEnvConfig

        load_config(ToyEnvConfig, dict(cfg.env))
    else:
        env = pytest.importorskip("tog_sim.env")
        load_config(env.EnvConfig, dict(cfg.env))


def test_committed_configs_inherit_at_most_two_deep():
    """A committed config is standalone or names a standalone base: every value is in at most two files."""
    import yaml

    deep = []
    for path in CONFIGS:
        chain, data = [path], yaml.safe_load(path.read_text()) or {}
        while data.get("base"):
            chain.append((chain[-1].parent / data["base"]).resolve())
            data = yaml.safe_load(chain[-1].read_text()) or {}
        if len(chain) > 2:
            deep.append(" -> ".join(p.name for p in chain))
    assert not deep, deep


def test_unknown_key_is_rejected():
    with pytest.raises(ConfigError, match="valid keys"):
        load_config(TrainConfig, {"ppo": {"horizn": 32}})
    with pytest.raises(ConfigError, match="divisible"):
        load_config(TrainConfig, {"num_envs": 10, "ppo": {"num_minibatches": 4}})


def test_base_chain_merges_mappings_key_by_key(tmp_path):
    (tmp_path / "a.yaml").write_text("num_envs: 64\nenv: {hand_action_mode: vae, stand_in_latent_dim: 2}\n"
                                     "ppo: {horizon: 16, num_minibatches: 4}\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.yaml").write_text("base: ../a.yaml\nenv: {stand_in_latent_dim: 3}\nseed: 5\n")
    cfg = load_train_config(tmp_path / "sub" / "b.yaml")
    assert cfg.env == {"hand_action_mode": "vae", "stand_in_latent_dim": 3}
    assert (cfg.seed, cfg.num_envs, cfg.ppo.horizon) == (5, 64, 16)


def test_base_chain_errors_name_the_file(tmp_path):
    (tmp_path / "loop.yaml").write_text("base: loop.yaml\n")
    with pytest.raises(ConfigError, match="loops"):
        load_train_config(tmp_path / "loop.yaml")
    (tmp_path / "orphan.yaml").write_text("base: missing.yaml\n")
    with pytest.raises(ConfigError, match="missing.yaml.*does not exist"):
        load_train_config(tmp_path / "orphan.yaml")


def test_experiment_arms_differ_from_the_shipped_config_only_where_they_say():
    root = Path(__file__).resolve().parents[1] / "training" / "configs"
    default = load_train_config(root / "imitation.yaml")
    # (the PPO-only arms, ppo_*, have their own PPO, reward and budget by design)
    arms = sorted(a for a in (root / "experiments").glob("*.yaml") if not a.stem.startswith("ppo_"))
    # the paper's 11 arms, the joint arm's demonstrator-tuning control, second seeds of VAE d3 and
    # d4, and the two arms without the target point in the observation
    assert len(arms) == 16
    offsets, observed = {}, {}
    for arm in arms:
        cfg = load_train_config(arm)
        observed[arm.stem] = (cfg.env.get("observe_object_category", True), cfg.env.get("observe_intent_target", True))
        assert cfg.total_env_steps == default.total_env_steps <= 10_000_000  # one budget, at most 10 M
        assert cfg.ppo == default.ppo and cfg.network == default.network
        assert cfg.env["reward"] == default.env["reward"] and cfg.num_envs == default.num_envs
        # the demonstrator differs only in its offsets, swept in the arm's own action space
        assert dataclasses.replace(cfg.demos, scripted_offsets=default.demos.scripted_offsets) == default.demos
        offsets[arm.stem] = cfg.demos.scripted_offsets
    assert offsets["joint_s0"] == offsets["joint_s1"] != offsets["joint_s0_vae_offsets"]
    assert offsets["joint_s0_vae_offsets"] == offsets["vae_d2_s0"] == default.demos.scripted_offsets
    assert offsets["pca_d2_s0"] == offsets["pca_d2_s1"] != offsets["vae_d2_s0"]
    for d in (3, 4):  # a second seed: the same action space, so the same offsets
        assert offsets[f"vae_d{d}"] == offsets[f"vae_d{d}_s1"]
    assert {a for a, seen in observed.items() if seen != (True, True)} == {
        "vae_d2_no_category", "vae_d2_no_target", "vae_d2_no_category_no_target"}
    assert observed["vae_d2_no_category_no_target"] == (False, False)


STAGED = Path(__file__).resolve().parents[1] / "training" / "configs" / "experiments"
SAVED = Path(__file__).resolve().parents[1] / "training" / "runs_saved"


def test_the_staged_recipe_resolves_stage_by_stage_to_the_saved_runs():
    """The ppo_vae_d2 arm at each stage's first step equals the train.yaml of the run that
    trained that stage (apart from init_from and the budget); the thresholds are the iterations
    at which each run started (8192 env steps per iteration)."""
    cfg = load_train_config(STAGED / "ppo_vae_d2.yaml")
    runs = ["ppo_vae_d2", "ppo_vae_d2_stage2", "ppo_vae_d2_stage3", "ppo_vae_d2_stage4"]
    starts = [0, 725, 1275, 1475]
    steps_per_iteration = cfg.num_envs * cfg.ppo.horizon
    assert [s.from_env_steps for s in cfg.stages] == [i * steps_per_iteration for i in starts[1:]]
    assert (cfg.total_env_steps, cfg.max_wall_time_s) == (17_500_000, 0)
    for k, (run, start) in enumerate(zip(runs, starts)):
        steps = start * steps_per_iteration
        assert cfg.stage_at(steps) == k and cfg.stage_at(steps - 1) == max(k - 1, 0)
        saved = load_config(TrainConfig, SAVED / run / "train.yaml")
        assert saved.stages == ()
        stage = dataclasses.replace(cfg, env=cfg.env_at(steps), stages=())
        budget = {"init_from": "", "total_env_steps": 0, "max_wall_time_s": 0.0}
        assert to_dict(dataclasses.replace(stage, **budget)) == to_dict(dataclasses.replace(saved, **budget)), run


@pytest.mark.parametrize("arm,mode", [("ppo_joint", "joint"), ("ppo_pca_d2", "pca")])
def test_the_action_space_arms_share_the_vae_arms_stages_and_budget(arm, mode):
    vae = load_train_config(STAGED / "ppo_vae_d2.yaml")
    other = load_train_config(STAGED / f"{arm}.yaml")
    assert vae.env["hand_action_mode"] == "vae" and other.env["hand_action_mode"] == mode
    assert dataclasses.replace(other, env=vae.env) == vae  # nothing else differs: stages, budget, PPO, net
    assert {k: v for k, v in other.env.items() if k != "hand_action_mode"} == \
        {k: v for k, v in vae.env.items() if k != "hand_action_mode"}


def _stages(*stages, env_kind="grasp"):
    return {"env_kind": env_kind, "stages": list(stages)}


def test_stage_schedules_are_validated_with_what_to_do():
    reward = {"reward": {"grasp": 1.0}}
    with pytest.raises(ConfigError, match="must increase.*in the order they start"):
        load_config(TrainConfig, _stages({"from_env_steps": 200, "env": reward}, {"from_env_steps": 100, "env": reward}))
    with pytest.raises(ConfigError, match="must increase"):
        load_config(TrainConfig, _stages({"from_env_steps": 100, "env": reward}, {"from_env_steps": 100, "env": reward}))
    with pytest.raises(ConfigError, match="positive integer.*env section"):
        load_config(TrainConfig, _stages({"from_env_steps": 0, "env": reward}))
    with pytest.raises(ConfigError, match="no env overrides"):
        load_config(TrainConfig, _stages({"from_env_steps": 10}))
    with pytest.raises(ConfigError, match=r"stages\[1\].*'episode_s'.*only reward, start_curriculum.*init_from"):
        load_config(TrainConfig, _stages({"from_env_steps": 10, "env": {"episode_s": 2.0, **reward}}))
    with pytest.raises(ConfigError, match="'toy' has no env fields that can change mid-run"):
        load_config(TrainConfig, _stages({"from_env_steps": 10, "env": {"reward_scales": {"reach": 2.0}}},
                                         env_kind="toy"))
    with pytest.raises(ConfigError, match="valid keys"):  # the stage itself is a strict schema too
        load_config(TrainConfig, _stages({"from_env_steps": 10, "env": reward, "at_iteration": 3}))
    cfg = load_config(TrainConfig, {"env": {"reward": {"grasp": 2.0, "lifted": 5.0}}, **_stages(
        {"from_env_steps": 10, "env": {"reward": {"grasp": 1.0}}},
        {"from_env_steps": 20, "env": {"start_curriculum": {"pregrasp_fraction": 0.5}}})})
    assert [cfg.stage_at(s) for s in (0, 9, 10, 19, 20, 10**9)] == [0, 0, 1, 1, 2, 2]
    assert cfg.env_at(25) == {"reward": {"grasp": 1.0, "lifted": 5.0}, "start_curriculum": {"pregrasp_fraction": 0.5}}
    assert cfg.env_at(5) == cfg.env == {"reward": {"grasp": 2.0, "lifted": 5.0}}
    assert load_config(TrainConfig, to_dict(cfg)) == cfg  # a run's train.yaml loads back


@pytest.mark.parametrize("probe", sorted(p.name for p in (SAVED / "probes").iterdir() if p.is_dir()))
def test_each_saved_probe_run_was_trained_by_its_committed_probe_config(probe):
    """docs/training.md's probe table quotes these runs: each one's train.yaml is what its config in
    training/configs/probes/ resolves to, so rerunning the command in that config reproduces it."""
    config = STAGED.parent / "probes" / f"{probe}.yaml"
    assert config.is_file(), f"training/runs_saved/probes/{probe} has no config {config}"
    saved = load_config(TrainConfig, SAVED / "probes" / probe / "train.yaml")
    assert to_dict(load_train_config(config)) == to_dict(saved)


def test_the_no_category_rl_arm_differs_from_ppo_vae_d2_only_in_what_it_observes():
    vae = load_train_config(STAGED / "ppo_vae_d2.yaml")
    arm = load_train_config(STAGED / "ppo_vae_d2_no_category.yaml")
    assert arm.env["observe_object_category"] is False and arm.env["observe_object_height_above_rest"] is True
    hidden = ("observe_object_category", "observe_object_height_above_rest")
    assert {k: v for k, v in arm.env.items() if k not in hidden} == {k: v for k, v in vae.env.items() if k not in hidden}
    assert vae.env.get("observe_object_category", True) and not vae.env.get("observe_object_height_above_rest", False)
    assert dataclasses.replace(arm, env=vae.env) == vae  # the stages, budget, PPO and net are the VAE arm's


def test_validation_select_ranks_checkpoints_by_the_worst_cell_when_asked():
    from training.run_dir import validation_score

    even = {"val_task_success_rate": 0.90, "val_success_rate": 0.95, "val_episode_return": 100.0,
            "val_task_success_hammer_use": 0.90, "val_task_success_light_bulb_handoff": 0.85}
    lopsided = {"val_task_success_rate": 0.93, "val_success_rate": 0.95, "val_episode_return": 100.0,
                "val_task_success_hammer_use": 1.00, "val_task_success_light_bulb_handoff": 0.60}
    assert validation_score(lopsided) > validation_score(even)
    assert validation_score(even, "worst_cell") > validation_score(lopsided, "worst_cell")
    assert validation_score(even, "worst_cell")[0] == 0.85
    with pytest.raises(ConfigError, match="worst_cell"):
        load_train_config({"validation_select": "worst"})
