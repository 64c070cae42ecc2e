# Stage 4 of the PPO-only run ppo_vae_d2: warm start from stage 3's iteration 1475
# (12.08 M env steps). Stage 3's pre-grasp starts (palm 3-8 cm above the target, 0.9 of the
# flashlight's episodes) did not get the policy to touch the flashlight in 1.6 M steps: sampled
# stochastically from such a start, the hand touched it in 1% of the steps and never grasped.
# Measured on the scripted grasp (the acceptance test, not a demonstration: nothing of it enters a
# loss or buffer): it closes with the palm site level with the target (0.001 / -0.018 m for the
# flashlight's use / handoff), below the lowest pre-grasp start. With an open hand above a lying
# 3.8 cm cylinder the grasp point cannot come nearer the target than ~6 cm, which is where the
# policy hovers; only closing the hand around the body brings it closer, and from 3-8 cm above,
# closing grasps nothing. Here the starts reach down to 0.5 cm above the target (accepted, i.e.
# IK converged and the open hand touches nothing, in 0.91 / 0.62 of the flashlight's draws), and
# the schedule restarts at this stage's first step and anneals to nominal starts within 3 M steps.
# python -m training.train --config training/configs/ppo_vae_d2_stage4.yaml --run-dir runs/experiments/ppo_vae_d2_stage4
# Stage 1 plus the changes of stages 2 and 3 (ppo_vae_d2_stage2.yaml, _stage3.yaml) and this stage's.
base: ppo_vae_d2_stage1.yaml
init_from: runs/experiments/ppo_vae_d2_stage3/checkpoints/iter_001475
env:
  reward:
    height_requires_clearance: true
    lift_requires_intent: true
  start_curriculum:
    pregrasp_fraction: 0.6
    anneal_start_env_steps: 12083200   # stage 3's iteration 1475: the schedule restarts here
    anneal_env_steps: 3000000
    height_range_m: [0.005, 0.05]
    object_scale:                      # stage 3's aim per object
      hammer: 0.3
      flashlight: 1.5
      light_bulb: 1.0
