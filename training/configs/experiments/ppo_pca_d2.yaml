# The paper's action-space table by RL: the ppo_vae_d2 recipe (PPO without demonstrations,
# robust randomization, grasp gate, start-state curriculum, privileged critic, the four stages in
# one run) with the hand acting
# in the PCA synergy (latent dim 2); same stages and budget as ppo_vae_d2
# (17.5 M env steps).
# python -m training.train --config training/configs/experiments/ppo_pca_d2.yaml --run-dir runs/experiments/ppo_pca_d2
base: ppo_vae_d2.yaml
env:
  hand_action_mode: pca
