# Demonstrator-tuning control for the joint arm: joint_s0 with the scripted demonstrator's
# offsets swept for the VAE d2 action space (the imitation recipe's) instead of its own joint sweep.
# It measures how much of an arm's success is the tuning of its demonstrator, not its action space.
# Everything not set here, the 2 M env-step budget included, comes from the imitation recipe (base). All arms: python -m training.experiments_imitation
# One arm: python -m training.train --config training/configs/experiments/joint_s0_vae_offsets.yaml --run-dir runs/experiments/joint_s0_vae_offsets
base: ../imitation.yaml
env:
  hand_action_mode: joint
seed: 0
