# Why our PPO is behind rl_games on the same env: stage 1 of ppo_vae_d2 with rl_games'
# net shape (MLP 256 -> GRU 128 -> heads): no MLP after the GRU (ours: network.mlp [128]).
# Budget: 2.05 M env steps (250 iterations), as the other probes.
# python -m training.train --config training/configs/probes/ppo_vae_d2_no_post_gru_mlp.yaml --run-dir runs/probes/ppo_vae_d2_no_post_gru_mlp
base: ../ppo_vae_d2_stage1.yaml
total_env_steps: 2048000
network:
  mlp: []
