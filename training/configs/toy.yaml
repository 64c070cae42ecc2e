# TEST ENV (training.toy_env): point-mass reach-close-lift; checks the trainer learns, in minutes.
env_kind: toy
env: {}
seed: 0
num_envs: 64
total_env_steps: 400000
checkpoint_every: 20
validation_every: 20
validation_trials: 60
validation_envs: 60
ppo:
  horizon: 32
  update_epochs: 4
  num_minibatches: 4
  learning_rate: 0.0003
  lr_schedule: adaptive
network:
  rnn_type: gru
  rnn_hidden: 64
  input_mlp: [128]
  mlp: [64]
