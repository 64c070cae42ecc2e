# Paper experiment arm (issue 8). Action space: 16 finger joint targets (no synergy), seed 1.
# Everything not set here, the 2 M env-step budget included, comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/joint_s1.yaml --run-dir runs/experiments/joint_s1
base: ../default.yaml
env:
  hand_action_mode: joint
seed: 1
