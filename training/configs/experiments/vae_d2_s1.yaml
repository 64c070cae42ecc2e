# Paper experiment arm (issue 8). Action space: VAE synergy, latent dim 2, seed 1.
# Everything not set here, the 2 M env-step budget included, comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/vae_d2_s1.yaml --run-dir runs/experiments/vae_d2_s1
base: ../default.yaml
seed: 1
