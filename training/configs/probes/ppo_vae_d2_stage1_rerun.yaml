# The control for the probes beside it: stage 1 of ppo_vae_d2 unchanged, rerun on the current
# code (the first stage-1 run predates later env changes, e.g. the pre-grasp start kept only
# if the open hand touches nothing; rl_games ran on the current code). Budget: 2.05 M env steps.
# python -m training.train --config training/configs/probes/ppo_vae_d2_stage1_rerun.yaml --run-dir runs/probes/ppo_vae_d2_stage1_rerun
base: ../ppo_vae_d2_stage1.yaml
total_env_steps: 2048000
