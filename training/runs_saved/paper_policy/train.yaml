env_kind: grasp
env:
  observation: paper
  physics:
    objects_at_rest: true
  hand_action_mode: vae
  stand_in_latent_dim: 2
  observe_object_category: true
  targets_path: package://tog_synergy/artifacts/targets.json
  reward:
    fingertips_to_target: 2.0
    palm_to_target: 2.0
    grasp: 2.0
    object_height: 40.0
    height_requires_touch: true
    height_requires_grasp: true
    lifted: 10.0
    palm_down: 0.5
  start_curriculum:
    pregrasp_fraction: 0.6
    anneal_env_steps: 10000000
    aim: part_grasp
  randomization:
    profile: robust_perception
synergy_path: null
seed: 0
num_envs: 256
physics_threads: 2
torch_threads: 1
update_torch_threads: 2
update_side_by_side: true
total_env_steps: 30000000
max_wall_time_s: 10800.0
checkpoint_every: 25
keep_checkpoints: 3
validation_every: 25
validation_trials: 120
validation_envs: 120
log_every: 1
init_from: ''
stages:
- from_env_steps: 5939200
  env:
    reward:
      height_requires_clearance: true
- from_env_steps: 10444800
  env:
    reward:
      lift_requires_intent: true
    start_curriculum:
      pregrasp_fraction: 0.6
      anneal_start_env_steps: 10543104
      anneal_env_steps: 5000000
      height_range_m:
      - 0.03
      - 0.08
      object_scale:
        hammer: 0.3
        flashlight: 1.5
        light_bulb: 1.0
      cell_scale:
        light_bulb/handoff: 1.5
- from_env_steps: 12083200
  env:
    start_curriculum:
      anneal_start_env_steps: 12083200
      anneal_env_steps: 3000000
      height_range_m:
      - 0.0
      - 0.05
- from_env_steps: 24010752
  env:
    start_curriculum:
      cell_weights:
        light_bulb/handoff: 3.0
stagger_episode_starts: true
ppo:
  horizon: 32
  bptt_length: 0
  update_epochs: 4
  num_minibatches: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_coef: 0.2
  clip_value_loss: false
  value_clip_coef: 0.2
  value_coef: 0.5
  entropy_coef: 0.001
  max_grad_norm: 1.0
  learning_rate: 0.0003
  lr_schedule: adaptive
  desired_kl: 0.01
  min_learning_rate: 0.0001
  max_learning_rate: 0.003
  normalize_advantages: true
  normalize_observations: true
  observation_clip: 5.0
  scale_returns: true
  bootstrap_time_limits: true
  action_squash: clip
demos:
  source: none
  scripted_offsets: {}
  episodes: 256
  num_envs: 128
  max_rounds: 10
  pretrain_updates: 400
  pretrain_batch: 32
  pretrain_learning_rate: 0.001
  bc_coef: 1.0
  bc_decay_iterations: 300
  bc_batch: 8
  dagger_rounds: 0
  dagger_envs: 128
  dagger_updates: 300
  dagger_focus: false
  dagger_keep_best: false
  critic_warmup_iterations: 30
  critic_warmup_learning_rate: 0.001
  value_detached: true
  freeze_normalizer: true
network:
  rnn_type: gru
  rnn_hidden: 128
  rnn_layers: 1
  input_mlp:
  - 256
  mlp:
  - 128
  activation: elu
  init_log_std: -0.7
  init_log_std_by_action: {}
  min_log_std: -5.0
  max_log_std: 1.0
  critic: separate
  critic_inputs: privileged
