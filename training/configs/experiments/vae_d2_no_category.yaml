# Paper experiment arm (issue 8). Ablation: VAE synergy, latent dim 2, without the object-category observation, seed 0.
# Everything not set here comes from the shipped policy's config (base). Run all arms: make experiments
# One arm: python -m training.train --config training/configs/experiments/vae_d2_no_category.yaml --run-dir runs/experiments/vae_d2_no_category
base: ../default.yaml
env:
  observe_object_category: false
seed: 0
total_env_steps: 10000000         # the same budget for every arm (issue 8: at most 10 M each)
max_wall_time_s: 0                # no wall-time cap: the step budget is the comparison
