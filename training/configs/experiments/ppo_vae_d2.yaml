# The arm ppo_vae_d2: the PPO-only recipe (no demonstrations, the robust randomization) as ONE run
# from scratch. The shipped policy of this recipe was trained in four runs, each warm-started
# (init_from) from the last checkpoint of the one before; here the same changes are a stage schedule
# (TrainConfig.stages) that the trainer applies when the env steps reach each threshold
# (docs/decisions.md tells why each stage was added):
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
# record carry over a stage switch. No demonstrations. Standalone: stage 0 is ../ppo_vae_d2_stage1.yaml.
# tests/test_train_configs.py checks that each stage here resolves to the saved train.yaml of its run
# (training/runs_saved/ppo_vae_d2*/train.yaml) apart from init_from and the budget.
# python -m training.train --config training/configs/experiments/ppo_vae_d2.yaml --run-dir runs/experiments/ppo_vae_d2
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
    anneal_env_steps: 10000000
  randomization:
    profile: robust
seed: 0
num_envs: 256
physics_threads: 2
torch_threads: 1
total_env_steps: 17500000
max_wall_time_s: 0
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
