# The paper's experiment under the imitation recipe. Action space: VAE synergy, latent dim 2, seed 0 (the imitation recipe's own setting at the experiment budget).
# Everything not set here, the 2 M env-step budget included, comes from the imitation recipe (base). All arms: python -m training.experiments_imitation
# One arm: python -m training.train --config training/configs/experiments/vae_d2_s0.yaml --run-dir runs/experiments/vae_d2_s0
base: ../imitation.yaml
seed: 0
