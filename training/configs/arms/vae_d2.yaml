# The sweep arm `vae_d2`: the paper's policy recipe (../paper_policy.yaml: PPO without
# demonstrations, the paper's observation without the grasp point, objects at rest, robust_perception)
# with the hand acting in the 2-D VAE synergy, as paper_policy.yaml (the action-space, latent-dim and category tables).
# Seeds 0, 1, 2 (training/arms.py, ARMS): one run each, runs/arms/vae_d2/s<seed>; its report, config,
# metrics and best weights go to docs/results/arms/vae_d2/s<seed>/. make experiments ARMS=vae_d2
base: ../paper_policy.yaml
# The budget, the same for every arm of the sweep: 12,000,000 env steps (1465 iterations of 256 envs x 32
# steps: 12,001,280), no wall-time cap, so every arm gets the same env steps on a loaded machine (its
# wall time is reported). paper_policy.yaml's schedule is laid out for 17.5 M env steps (its last stage
# starts at 12.08 M), so every env-step figure of it is scaled by 12/17.5 here and rounded to a whole
# iteration (8,192 env steps): the stages from 4.07 / 7.16 / 8.28 M (were 5.94 / 10.44 / 12.08 M) and the
# curriculum's anneals (10 / 5 / 3 M -> 6.86 / 3.43 / 2.06 M). tests/test_sweep_arms.py checks that every
# arm's schedule is paper_policy.yaml's scaled so, and that the arms differ only in their hand and
# observation lines under env.
total_env_steps: 12000000
max_wall_time_s: 0
env:
  start_curriculum:
    anneal_env_steps: 6856704     # (10,000,000)
stages:
  - from_env_steps: 4071424       # iteration 497 (paper_policy: 5,939,200): height reward only clear of the table
    env:
      reward:
        height_requires_clearance: true
  - from_env_steps: 7159808       # iteration 874 (10,444,800): lift terms only at the intent's part; curriculum aimed per object
    env:
      reward:
        lift_requires_intent: true
      start_curriculum:
        pregrasp_fraction: 0.6
        anneal_start_env_steps: 7233536   # (10,543,104)
        anneal_env_steps: 3432448         # (5,000,000)
        height_range_m: [0.03, 0.08]
        object_scale:
          hammer: 0.3
          flashlight: 1.5
          light_bulb: 1.0
        cell_scale:
          light_bulb/handoff: 1.5
  - from_env_steps: 8282112       # iteration 1011 (12,083,200): pre-grasp starts down to the target's height
    env:
      start_curriculum:
        anneal_start_env_steps: 8282112
        anneal_env_steps: 2056192         # (3,000,000)
        height_range_m: [0.0, 0.05]
