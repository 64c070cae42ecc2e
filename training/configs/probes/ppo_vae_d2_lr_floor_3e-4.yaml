# Why our PPO is behind rl_games on the same env (docs/training.md, "A library PPO side by
# side"): stage 1 of ppo_vae_d2 with the adaptive learning rate floored at 3e-4 instead of 1e-4.
# Ours sat at its 1e-4 floor for most of stage 1 (per-minibatch KL spikes over 2 x 0.01) while
# rl_games' adaptive rate stayed at 3e-4 to 4.5e-4; ours also kept a higher policy std (0.40 vs 0.35
# at iteration 340). Budget: 2.05 M env steps (250 iterations), where rl_games had lifted in 30% of
# training episodes and ours in none.
# python -m training.train --config training/configs/probes/ppo_vae_d2_lr_floor_3e-4.yaml --run-dir runs/probes/ppo_vae_d2_lr_floor_3e-4
base: ../ppo_vae_d2_stage1.yaml
total_env_steps: 2048000
ppo:
  min_learning_rate: 0.0003
