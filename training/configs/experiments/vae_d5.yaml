# Paper experiment arm (issue 8). Latent dims: VAE synergy, latent dim 5, seed 0.
# Everything not set here comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/vae_d5.yaml --run-dir runs/experiments/vae_d5
base: ../default.yaml
env:
  stand_in_latent_dim: 5
seed: 0
total_env_steps: 10000000         # the same budget for every arm (issue 8: at most 10 M each)
max_wall_time_s: 0                # no wall-time cap: the step budget is the comparison
