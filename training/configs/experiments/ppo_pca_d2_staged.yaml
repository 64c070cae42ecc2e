# Issue 16, the paper's action-space table by RL: the staged ppo_vae_d2 recipe (ppo_vae_d2_staged.yaml:
# the four stages of the shipped policy in one run, 17.5 M env steps or 3 h) with the hand acting in
# the PCA synergy (latent dim 2), as ppo_pca_d2.yaml; same stages and budget as ppo_vae_d2_staged.
# python -m training.train --config training/configs/experiments/ppo_pca_d2_staged.yaml --run-dir runs/experiments/ppo_pca_d2_staged
base: ppo_vae_d2_staged.yaml
env:
  hand_action_mode: pca
