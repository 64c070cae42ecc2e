# Stage 2 of the PPO-only run ppo_vae_d2: the same arm, warm-started from stage 1's
# checkpoint, with one reward change. Stage 1 (training/configs/experiments/ppo_vae_d2.yaml) learned
# to reach, grasp (70% of nominal-start episodes) and raise the object about 10 cm, then sat in a
# local optimum: in half of its grasped, raised steps the hand or the object touched the table (the
# object tipped up, or held in a claw pressed on the table) and it never lifted 0.245 m in 6 M
# steps (docs/decisions.md). Here the height reward pays only while neither the object nor the hand
# touches the table, so only a lift earns it. Counters (iterations, env steps, wall time, the
# curriculum's schedule) carry on from stage 1; no demonstrations in either stage.
# python -m training.train --config training/configs/ppo_vae_d2_stage2.yaml --run-dir runs/experiments/ppo_vae_d2_stage2
base: ppo_vae_d2_stage1.yaml
init_from: runs/experiments/ppo_vae_d2_stage1/checkpoints/iter_000725
env:
  reward:
    height_requires_clearance: true
