# Paper experiment arm (issue 8). Action space: VAE synergy, latent dim 2, seed 0 (the shipped policy's setting at the experiment budget).
# Everything not set here, the 2 M env-step budget included, comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/vae_d2_s0.yaml --run-dir runs/experiments/vae_d2_s0
base: ../default.yaml
seed: 0
