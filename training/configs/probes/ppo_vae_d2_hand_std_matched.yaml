# Why VAE d2 grasps later than PCA d2 (docs/training.md, "A library PPO side by
# side"): stage 1 of ppo_vae_d2 with the hand's initial exploration noise lowered so that it
# moves the finger targets as much as PCA d2's does. One unit of action moves the VAE d2 fingers
# 2.67 / 2.08 rad along its two axes and PCA d2's 2.43 / 0.73 (python -m tog_synergy.action_geometry):
# at std 0.5 on both, about 1.69 against 1.27 rad per step; exp(-0.29) = 0.75 brings the VAE's to 1.27.
# The arm keeps its log std -0.7. Budget: 3.5 M env steps (the 2.05 M probes could not be read:
# take-off sits at their edge); needs a second seed and the control at the same budget.
# python -m training.train --config training/configs/probes/ppo_vae_d2_hand_std_matched.yaml --run-dir runs/probes/ppo_vae_d2_hand_std_matched
base: ../ppo_vae_d2_stage1.yaml
total_env_steps: 3506176          # 428 iterations of 8192
network:
  init_log_std_by_action:
    synergy_latent: -0.99
