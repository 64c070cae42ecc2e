"""The sweep's arms: one config each on the paper's policy recipe, the same budget for all, the
recipe's stage schedule scaled into it, and each arm differing only in what its table varies."""

import dataclasses
from pathlib import Path

import pytest

from tog_sim.config import to_dict
from training.arms import ARMS, ARMS_DIR, RunSpec, arm_config_path, grid
from training.config import load_train_config

REPO = Path(__file__).resolve().parents[1]
PAPER_POLICY = REPO / "training" / "configs" / "paper_policy.yaml"
BUDGET = 12_000_000
SCHEDULE_ENV_STEPS = 17_500_000
"""The length paper_policy.yaml's stage schedule is laid out for (stage 3 starts at 12.08 M); the
recipe's own budget runs past it, with a stage of its own there (more episodes of the bulb's handoff,
the one cell that lagged). The arms scale the schedule by BUDGET / SCHEDULE_ENV_STEPS, without that stage."""
ITERATION = 256 * 32  # env steps per iteration of the recipe: a schedule step lands on one
ENV_STEP_FIELDS = ("from_env_steps", "anneal_env_steps", "anneal_start_env_steps")
ARM_ENV = {  # what each arm sets over the recipe's env (besides the scaled curriculum)
    "joint": {"hand_action_mode": "joint"},
    "pca_d2": {"hand_action_mode": "pca", "stand_in_latent_dim": 2},
    "vae_d2": {},
    "vae_d1": {"stand_in_latent_dim": 1},
    "vae_d3": {"stand_in_latent_dim": 3},
    "vae_d4": {"stand_in_latent_dim": 4},
    "vae_d5": {"stand_in_latent_dim": 5},
    "vae_d2_no_category": {"observe_object_category": False, "observe_object_height_above_rest": True},
}


def _scaled(value, factor):
    """The recipe's env-step figure scaled into the budget, rounded to a whole iteration."""
    return round(value * factor / ITERATION) * ITERATION


def _scale_env_steps(tree, factor):
    if isinstance(tree, dict):
        return {k: (_scaled(v, factor) if k in ENV_STEP_FIELDS else _scale_env_steps(v, factor)) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_scale_env_steps(v, factor) for v in tree]
    return tree


def test_the_grid_is_the_papers_arms_with_3_seeds_for_the_action_spaces_and_2_for_the_rest():
    assert ARMS == {"joint": (0, 1, 2), "pca_d2": (0, 1, 2), "vae_d2": (0, 1, 2), "vae_d1": (0, 1),
                    "vae_d3": (0, 1), "vae_d4": (0, 1), "vae_d5": (0, 1), "vae_d2_no_category": (0, 1)}
    assert len(grid()) == 19
    assert sorted(p.stem for p in ARMS_DIR.glob("*.yaml")) == sorted(ARMS)


@pytest.mark.parametrize("arm", list(ARMS))
def test_each_arm_is_the_recipe_scaled_into_the_common_budget_with_only_its_own_env_lines(arm):
    recipe = load_train_config(PAPER_POLICY)
    cfg = load_train_config(arm_config_path(arm))
    assert cfg.total_env_steps == BUDGET and cfg.max_wall_time_s == 0
    assert cfg.demos.source == "none" and cfg.init_from == ""
    factor = BUDGET / SCHEDULE_ENV_STEPS
    schedule = [s for s in recipe.stages if s.from_env_steps < SCHEDULE_ENV_STEPS]  # not the recipe's extension past it
    expected_stages = _scale_env_steps([to_dict(s) for s in schedule], factor)
    assert [to_dict(s) for s in cfg.stages] == expected_stages
    assert all(s.from_env_steps < BUDGET for s in cfg.stages)  # every stage runs inside the budget
    curriculum = {**recipe.env["start_curriculum"],
                  "anneal_env_steps": _scaled(recipe.env["start_curriculum"]["anneal_env_steps"], factor)}
    assert cfg.env == {**recipe.env, **ARM_ENV[arm], "start_curriculum": curriculum}
    # nothing else differs from the recipe
    same = dataclasses.replace(cfg, total_env_steps=recipe.total_env_steps, max_wall_time_s=recipe.max_wall_time_s,
                               stages=recipe.stages, env=recipe.env)
    assert len(recipe.stages) - len(schedule) == 1  # stage 4, past the schedule
    assert to_dict(same) == to_dict(recipe)


def test_a_run_is_its_arms_config_with_its_seed_and_the_env_it_builds_is_the_arms():
    from training.envs import make_env

    layouts = {}
    for arm in ("joint", "pca_d2", "vae_d3", "vae_d2_no_category"):
        cfg = RunSpec(arm, 2).config()
        assert cfg.seed == 2
        env, env_cfg, decoder = make_env(cfg.env_kind, cfg.env_at(0), 2, 1, cfg.synergy_path)
        layouts[arm] = [name for name, _ in env.observation_layout]
        assert env_cfg.observation == "paper" and env_cfg.randomization.profile == "robust_perception"
        assert "target_pos" not in layouts[arm]  # the paper's observation: no grasp point
        if arm == "joint":
            assert decoder is None and env.action_dim == 6 + 16
        else:
            assert decoder.latent_dim == int(arm.split("_d")[1][0]) and env.action_dim == 6 + decoder.latent_dim
            assert type(decoder).__name__ == ("PCASynergy" if arm.startswith("pca") else "VAESynergy")
    assert "object_onehot" in layouts["vae_d3"] and "object_pos" in layouts["vae_d3"]
    assert "object_onehot" not in layouts["vae_d2_no_category"]
    assert "object_pos_above_rest" in layouts["vae_d2_no_category"] and "object_pos" not in layouts["vae_d2_no_category"]


def test_grid_picks_arms_and_seeds_and_names_what_is_unknown():
    assert [s.key for s in grid(["vae_d1", "joint"], [1])] == ["vae_d1/s1", "joint/s1"]
    assert RunSpec("joint", 1).run_dir(Path("r")) == Path("r/joint/s1")
    assert RunSpec("joint", 1).report_dir(Path("d")) == Path("d/joint/s1")
    with pytest.raises(ValueError, match="unknown arm.*vae_d7.*the sweep's arms: joint"):
        grid(["vae_d7"])
    with pytest.raises(ValueError, match="seed.* 2 are not planned for vae_d1 .*training/arms.py"):
        grid(["vae_d1"], [2])
    with pytest.raises(FileNotFoundError, match="has no config .*the configs there: joint"):
        arm_config_path("vae_d7")


def test_make_experiments_names_an_imitation_arm_and_the_command_that_runs_it():
    from training import experiments

    with pytest.raises(SystemExit, match=r"ppo_joint: .*`python -m training.experiments_imitation --arms ppo_joint`"):
        experiments.main(["--arms", "ppo_joint", "--plan"])
