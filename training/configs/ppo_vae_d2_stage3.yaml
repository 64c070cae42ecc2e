# Stage 3 of the PPO-only run ppo_vae_d2: warm start from stage 2's last checkpoint
# (iteration 1275, 10.54 M env steps, 6237 s), two changes, each aimed at a failure measured on
# stage 2's chosen checkpoint (docs/decisions.md):
# - the flashlight is never touched (0 contact steps from the nominal start, and from a pre-grasp
#   start too: the hand hovers 5.5 cm from the target), although the scripted grasp lifts it under
#   the same randomization (so it is reachable in this action space): the start-state curriculum
#   restarts at this stage's first step, aimed at the flashlight (factor 1.5 on the share) and the
#   light bulb, little at the hammer (it succeeds from the nominal start in 0.99), with the hand
#   starting lower above the target, and anneals to nominal starts again within 5 M steps;
# - the light bulb is lifted by its use part whatever the intent (handoff intent accuracy 0.001):
#   the lift terms now pay only while the grasp point is nearest the commanded intent's target.
# Counters (iterations, env steps, wall time) carry on; the run stops at 3 h of training wall time
# over all stages (max_wall_time_s) or 30 M env steps. No demonstrations in any stage.
# python -m training.train --config training/configs/ppo_vae_d2_stage3.yaml --run-dir runs/experiments/ppo_vae_d2_stage3
# Stage 1 plus stage 2's change (the height reward only clear of the table) and this stage's.
base: ppo_vae_d2_stage1.yaml
init_from: runs/experiments/ppo_vae_d2_stage2/checkpoints/iter_001275
env:
  reward:
    height_requires_clearance: true
    lift_requires_intent: true
  start_curriculum:
    pregrasp_fraction: 0.6
    anneal_start_env_steps: 10543104   # stage 2's last step: the schedule restarts here
    anneal_env_steps: 5000000
    height_range_m: [0.03, 0.08]
    object_scale:
      hammer: 0.3
      flashlight: 1.5
      light_bulb: 1.0
