# Stage 1 of the ppo_vae_d2 recipe (issues 15 and 16; the whole recipe as one run is
# experiments/ppo_vae_d2.yaml, whose stage 0 this is). PPO without demonstrations (the paper's method) in the VAE d2 synergy space,
# trained under the `robust` domain randomization (tog_sim/randomization.py), which covers every
# make eval-robust condition. No scripted actions in any loss or buffer (demos.source: none).
# What helps PPO here, each switched by config: a grasp gate on the height reward and a small grasp
# term, reach terms small against the lift, a start-state curriculum computed from geometry (a share
# of training episodes starts with the open hand above the target, by IK) annealed to 0 after 10 M
# steps, and a separate critic reading privileged state (contacts, object twist, lift, physics factors).
# Evaluation and validation always start from the nominal start (validation under the same randomization).
# The library-PPO comparison (training.library_ppo, docs/training.md) runs this config.
# python -m training.train --config training/configs/ppo_vae_d2_stage1.yaml --run-dir runs/experiments/ppo_vae_d2_stage1
base: default.yaml
seed: 0
total_env_steps: 30000000
max_wall_time_s: 10800
demos:
  source: none
env:
  reward:
    fingertips_to_target: 2.0     # authors 15: reach is a guide, not the goal (pressed on the target it pays 4 per step at most)
    palm_to_target: 2.0           # authors 25
    grasp: 2.0                    # thumb and at least one other finger on the object
    object_height: 40.0           # per metre of lift, capped at 0.30 m: 12 per step at the cap
    height_requires_touch: true
    height_requires_grasp: true   # no height reward for pressing or tipping the object
    lifted: 10.0
    palm_down: 0.5
  start_curriculum:
    pregrasp_fraction: 0.6
    anneal_env_steps: 10000000    # nominal starts only for the last 20 M steps
  randomization:
    profile: robust
ppo:
  horizon: 32
  update_epochs: 4
  num_minibatches: 4
  learning_rate: 0.0003
  lr_schedule: adaptive
  desired_kl: 0.01
  min_learning_rate: 0.0001
  entropy_coef: 0.001
  gamma: 0.99
  gae_lambda: 0.95
network:
  init_log_std: -0.7              # std 0.5 at the start
  critic: separate                # the critic's own trunk: value gradients never move the actor's features
  critic_inputs: privileged       # asymmetric actor-critic: the critic also reads env.privileged_observation()
