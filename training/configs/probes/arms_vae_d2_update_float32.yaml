# Probe: does a bfloat16 update (update_precision) learn as the float32 one does, per env step?
# The sweep arm vae_d2 (training/configs/arms/vae_d2.yaml, copied: configs inherit two deep at most),
# seed 0, to 4.5 M env steps, where lifting begins; this file and its twin
# (arms_vae_d2_update_{float32,bfloat16}.yaml) differ only in update_precision.
#   python -m training.train --config training/configs/probes/arms_vae_d2_update_float32.yaml \
#       --run-dir runs/probes/arms_vae_d2_update_float32
base: ../paper_policy.yaml
# The arm's schedule (stages and anneals scaled from paper_policy.yaml to its 12 M budget), cut at 4.5 M.
total_env_steps: 4505600          # 550 iterations; the arm runs to 12 M
max_wall_time_s: 0
env:
  start_curriculum:
    anneal_env_steps: 6856704     # (10,000,000)
stages:
  - from_env_steps: 4071424       # iteration 497 (paper_policy: 5,939,200): height reward only clear of the table
    env:
      reward:
        height_requires_clearance: true
  - from_env_steps: 7159808       # iteration 874 (10,444,800): lift terms only at the intent's part; curriculum aimed per object
    env:
      reward:
        lift_requires_intent: true
      start_curriculum:
        pregrasp_fraction: 0.6
        anneal_start_env_steps: 7233536   # (10,543,104)
        anneal_env_steps: 3432448         # (5,000,000)
        height_range_m: [0.03, 0.08]
        object_scale:
          hammer: 0.3
          flashlight: 1.5
          light_bulb: 1.0
        cell_scale:
          light_bulb/handoff: 1.5
  - from_env_steps: 8282112       # iteration 1011 (12,083,200): pre-grasp starts down to the target's height
    env:
      start_curriculum:
        anneal_start_env_steps: 8282112
        anneal_env_steps: 2056192         # (3,000,000)
        height_range_m: [0.0, 0.05]
update_precision: float32
