# The paper's experiment under the imitation recipe. Ablation: VAE synergy, latent dim 2, without the object category and without the intent's target point in the observation (the paper's ablation), seed 0.
# Everything not set here, the 2 M env-step budget included, comes from the imitation recipe (base). All arms: python -m training.experiments_imitation
# One arm: python -m training.train --config training/configs/experiments/vae_d2_no_category_no_target.yaml --run-dir runs/experiments/vae_d2_no_category_no_target
base: ../imitation.yaml
env:
  observe_object_category: false
  observe_intent_target: false
seed: 0
