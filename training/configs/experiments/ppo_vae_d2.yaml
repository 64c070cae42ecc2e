# Issues 15 and 16, the arm ppo_vae_d2: the shipped PPO-only recipe (no demonstrations, the robust
# randomization) as ONE run from scratch. The shipped policy
# was trained in four runs, each warm-started (init_from) from the last checkpoint of the one
# before; here the same changes are a stage schedule (TrainConfig.stages) that the trainer applies
# when the env steps reach each threshold (docs/decisions.md tells why each stage was added):
# - stage 0, iterations 1-725: ../ppo_vae_d2_stage1.yaml as it is;
# - stage 1 from iteration 725 (5,939,200 env steps): ../ppo_vae_d2_stage2.yaml, height reward only clear of the table;
# - stage 2 from iteration 1275 (10,444,800): ../ppo_vae_d2_stage3.yaml, lift terms gated by the intent,
#   the curriculum restarted and aimed per object (its anneal starts at 10,543,104, as in that file);
# - stage 3 from iteration 1475 (12,083,200): ../ppo_vae_d2_stage4.yaml, pre-grasp starts down to 0.5 cm.
# The shipped checkpoint was best at iteration 2125 (17,408,000 env steps, 3 h of training); this
# run's budget is 17.5 M env steps, with no wall-time cap: the action-space arms ppo_joint and
# ppo_pca_d2, based on this file, get the same env steps on a loaded machine too (the wall time is
# reported). Unlike the four runs, the optimizer (Adam moments and the adaptive learning rate; a
# warm start began each stage afresh at 3e-4), the episodes in progress and the best-validation
# record carry over a stage switch. No demonstrations.
# tests/test_train_configs.py checks that each stage here resolves to the saved train.yaml of its run
# (training/runs_saved/ppo_vae_d2*/train.yaml) apart from init_from and the budget.
# make experiments ARMS=ppo_vae_d2  (or: python -m training.train --config training/configs/experiments/ppo_vae_d2.yaml --run-dir runs/experiments/ppo_vae_d2)
base: ../ppo_vae_d2_stage1.yaml
total_env_steps: 17500000
max_wall_time_s: 0
stages:
  - from_env_steps: 5939200       # iteration 725: stage 2
    env:
      reward:
        height_requires_clearance: true
  - from_env_steps: 10444800      # iteration 1275: stage 3
    env:
      reward:
        lift_requires_intent: true
      start_curriculum:
        pregrasp_fraction: 0.6
        anneal_start_env_steps: 10543104
        anneal_env_steps: 5000000
        height_range_m: [0.03, 0.08]
        object_scale:
          hammer: 0.3
          flashlight: 1.5
          light_bulb: 1.0
  - from_env_steps: 12083200      # iteration 1475: stage 4
    env:
      start_curriculum:
        anneal_start_env_steps: 12083200
        anneal_env_steps: 3000000
        height_range_m: [0.005, 0.05]
