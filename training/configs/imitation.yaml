# The imitation recipe, retired (the shipped recipe is paper_policy.yaml: PPO alone): VAE synergy
# action space, latent dim 2, object category observed; scripted demonstrations, behaviour cloning
# and DAgger, then a short PPO fine-tune. Its policy is kept as policies/imitation, and the imitation
# experiment arms (experiments/{joint,pca_d2,vae_d*}_*.yaml) are deltas of this file.
# python -m training.train --config training/configs/imitation.yaml --run-dir runs/imitation
env_kind: grasp
env:
  hand_action_mode: vae
  stand_in_latent_dim: 2          # latent dim of the synergy (and of the stand-in until the artifact exists)
  observe_object_category: true
  targets_path: package://tog_synergy/artifacts/targets.json   # k-means grasp targets (synergy pipeline)
  reward:
    object_height: 100.0          # per metre of lift (authors: 15); 0.245 m now pays about as much as the lifted bonus
    height_requires_touch: true   # only while the object touches the hand
seed: 0
num_envs: 256
physics_threads: 2
torch_threads: 1
total_env_steps: 2000000          # PPO fine-tuning peaks about 20 iterations after the warm-up, then drifts down (docs/decisions.md)
max_wall_time_s: 10800            # ... and 3 h of training wall time
checkpoint_every: 25
keep_checkpoints: 3
validation_every: 25
validation_trials: 120            # 20 per object x intent cell, validation seeds (never evaluation seeds)
validation_envs: 120
log_every: 1
stagger_episode_starts: true      # envs' episodes out of phase, so each rollout holds every phase
demos:                            # behaviour-cloning warm start (training/demos.py); PPO alone had 0 lifts after 4.2 M steps
  source: scripted                # successful episodes of tog_sim.scripted.ScriptedGrasp in this env (VAE latent actions)
  scripted_offsets:               # [along fingers, across, height] m for the k-means targets: python -m training.sweep_scripted
    hammer/use: [0.0, -0.02, -0.02]
    hammer/handoff: [-0.02, 0.01, -0.012]
    flashlight/use: [-0.02, -0.02, -0.02]
    flashlight/handoff: [0.0, -0.02, -0.02]
    light_bulb/use: [0.02, -0.01, -0.004]
    light_bulb/handoff: [0.03, -0.03, -0.025]   # the wide sweep's only 4/4 point (neighbourhood 0.22: fragile)
  dagger_rounds: 14               # the cloned policy acts, the scripted grasp labels its states, BC again
  dagger_envs: 256                # (4 rounds of 128: validation success 0.76, intent accuracy 0.98)
  dagger_updates: 400
  dagger_focus: true              # rounds draw cells by the cloned policy's failure rate (flashlight/use was 0.07 with uniform rounds)
  episodes: 512
  num_envs: 128
  pretrain_updates: 800           # BC alone (256 episodes, 400 updates): validation success 0.48, intent accuracy 1.0
  critic_warmup_iterations: 30    # fit the value head first (actor frozen): PPO on an untrained critic undid the BC policy
  bc_coef: 1.0                    # BC term in the PPO loss, decaying linearly ...
  bc_decay_iterations: 1000       # ... to 0 over 1000 iterations after the warm-up (8 M env steps)
  bc_batch: 32
ppo:
  horizon: 32
  bptt_length: 0                  # BPTT over the whole 32-step rollout sequence
  update_epochs: 4
  num_minibatches: 1              # full batch (256 envs x 32 steps): fine-tuning needs low-noise steps
  gamma: 0.99
  gae_lambda: 0.95
  clip_coef: 0.2
  clip_value_loss: false          # measured on the toy env: value clipping slowed or broke learning
  value_coef: 0.5
  entropy_coef: 0.001
  max_grad_norm: 1.0
  learning_rate: 0.00001          # fine-tuning a cloned policy: lr 3e-5 (4 minibatches) still undid it in 15 iterations
  lr_schedule: constant
  desired_kl: 0.01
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
  init_log_std: -2.3              # std 0.1: with std 0.37 the cloned grasp lifted in 0.4% of stochastic rollouts
