# paper_policy.yaml's recipe with two changes aimed at the bulb's handoff, the cell that lags: the cell
# drawn 3 times as often as each other one from the second stage on (instead of from 24.0 M env steps),
# and best/ chosen by the worst cell's validation (validation_select) on 30 trials a cell.
#   make train CONFIG=training/configs/paper_policy_balanced.yaml RUN=runs/paper_policy_balanced
base: paper_policy.yaml
validation_select: worst_cell     # the per-cell bar (every cell >= 0.80) decides which checkpoint ships
validation_trials: 180            # 30 per object x intent cell, validation seeds (never evaluation seeds)
validation_envs: 180
# The stages replace paper_policy.yaml's (a list is replaced, not merged): its three, the cell
# weighting in the second, no fourth.
stages:
  - from_env_steps: 5939200       # height reward only clear of the table (no pushing the object up an edge)
    env:
      reward:
        height_requires_clearance: true
  - from_env_steps: 10444800      # lift terms only when the grasp point is the intent's; curriculum aimed per object
    env:
      reward:
        lift_requires_intent: true
      start_curriculum:
        pregrasp_fraction: 0.6
        anneal_start_env_steps: 10543104
        anneal_env_steps: 5000000
        height_range_m: [0.03, 0.08]
        object_scale:
          hammer: 0.3
          flashlight: 1.5
          light_bulb: 1.0
        cell_scale:
          light_bulb/handoff: 1.5     # lifted by the glass whatever the intent without it
        cell_weights:
          light_bulb/handoff: 3.0     # the cell that lags gets 3/8 of the episodes
  - from_env_steps: 12083200      # pre-grasp starts down to the target's height, where the flashlight is lifted
    env:
      start_curriculum:
        anneal_start_env_steps: 12083200
        anneal_env_steps: 3000000
        height_range_m: [0.0, 0.05]
