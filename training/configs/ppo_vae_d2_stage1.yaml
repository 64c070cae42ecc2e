# Stage 1 of the ppo_vae_d2 recipe (the whole recipe as one run is experiments/ppo_vae_d2.yaml,
# whose stage 0 this is; stages 2-4 are this file plus their changes). PPO without demonstrations
# (the paper's method) in the VAE d2 synergy space, trained under the `robust` domain randomization
# (tog_sim/randomization.py), which covers every make eval-robust condition. No scripted actions in
# any loss or buffer (demos.source: none).
# What helps PPO here, each switched by config: a grasp gate on the height reward and a small grasp
# term, reach terms small against the lift, a start-state curriculum computed from geometry (a share
# of training episodes starts with the open hand above the target, by IK) annealed to 0 after 10 M
# steps, and a separate critic reading privileged state (contacts, object twist, lift, physics factors).
# Evaluation and validation always start from the nominal start (validation under the same randomization).
# The library-PPO comparison (training.library_ppo, docs/training.md) runs this config.
# Standalone; the run trained from it saved this file resolved as training/runs_saved/ppo_vae_d2/train.yaml.
# python -m training.train --config training/configs/ppo_vae_d2_stage1.yaml --run-dir runs/experiments/ppo_vae_d2_stage1
env_kind: grasp
env:
  hand_action_mode: vae
  stand_in_latent_dim: 2          # latent dim of the synergy (and of the stand-in until the artifact exists)
  observe_object_category: true
  targets_path: package://tog_synergy/artifacts/targets.json   # k-means grasp targets (synergy pipeline)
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
seed: 0
num_envs: 256
physics_threads: 2
torch_threads: 1
total_env_steps: 30000000
max_wall_time_s: 10800
checkpoint_every: 25
keep_checkpoints: 3
validation_every: 25
validation_trials: 120            # 20 per object x intent cell, validation seeds (never evaluation seeds)
validation_envs: 120
log_every: 1
stagger_episode_starts: true      # envs' episodes out of phase, so each rollout holds every phase
demos:
  source: none                    # PPO alone; the settings below are the imitation recipe's, unused here,
  scripted_offsets:               # kept so that this file resolves to the saved run's train.yaml
    hammer/use: [0.0, -0.02, -0.02]
    hammer/handoff: [-0.02, 0.01, -0.012]
    flashlight/use: [-0.02, -0.02, -0.02]
    flashlight/handoff: [0.0, -0.02, -0.02]
    light_bulb/use: [0.02, -0.01, -0.004]
    light_bulb/handoff: [0.03, -0.03, -0.025]
  dagger_rounds: 14
  dagger_envs: 256
  dagger_updates: 400
  dagger_focus: true
  episodes: 512
  num_envs: 128
  pretrain_updates: 800
  critic_warmup_iterations: 30
  bc_coef: 1.0
  bc_decay_iterations: 1000
  bc_batch: 32
ppo:
  horizon: 32
  bptt_length: 0                  # BPTT over the whole 32-step rollout sequence
  update_epochs: 4
  num_minibatches: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_coef: 0.2
  clip_value_loss: false          # measured on the toy env: value clipping slowed or broke learning
  value_coef: 0.5
  entropy_coef: 0.001
  max_grad_norm: 1.0
  learning_rate: 0.0003
  lr_schedule: adaptive
  desired_kl: 0.01
  min_learning_rate: 0.0001
  normalize_observations: true
  scale_returns: true
  bootstrap_time_limits: true
  action_squash: clip
network:
  rnn_type: gru
  rnn_hidden: 128
  rnn_layers: 1
  input_mlp: [256]
  mlp: [128]
  activation: elu
  init_log_std: -0.7              # std 0.5 at the start
  critic: separate                # the critic's own trunk: value gradients never move the actor's features
  critic_inputs: privileged       # asymmetric actor-critic: the critic also reads env.privileged_observation()
