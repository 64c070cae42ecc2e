# The paper's experiment under the imitation recipe. Action space: VAE synergy, latent dim 2, seed 1.
# Everything not set here, the 2 M env-step budget included, comes from the imitation recipe (base). All arms: python -m training.experiments_imitation
# One arm: python -m training.train --config training/configs/experiments/vae_d2_s1.yaml --run-dir runs/experiments/vae_d2_s1
base: ../imitation.yaml
seed: 1
