# The paper's experiment under the imitation recipe. Ablation: VAE synergy, latent dim 2, without the object-category observation, seed 0.
# Everything not set here, the 2 M env-step budget included, comes from the imitation recipe (base). All arms: python -m training.experiments_imitation
# One arm: python -m training.train --config training/configs/experiments/vae_d2_no_category.yaml --run-dir runs/experiments/vae_d2_no_category
base: ../imitation.yaml
env:
  observe_object_category: false
seed: 0
