# Paper experiment arm (issue 8). Action space: PCA synergy (eigengrasps), latent dim 2, seed 1.
# Everything not set here, the 2 M env-step budget included, comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/pca_d2_s1.yaml --run-dir runs/experiments/pca_d2_s1
base: ../default.yaml
env:
  hand_action_mode: pca
seed: 1
