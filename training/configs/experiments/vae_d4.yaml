# Paper experiment arm (issue 8). Latent dims: VAE synergy, latent dim 4, seed 0.
# Everything not set here, the 2 M env-step budget included, comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/vae_d4.yaml --run-dir runs/experiments/vae_d4
base: ../default.yaml
env:
  stand_in_latent_dim: 4
seed: 0
