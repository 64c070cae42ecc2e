# Probe: is the intent gate what keeps the paper's policy from lifting the flashlight?
# At the end of paper_policy.yaml's budget the policy grasps the flashlight (thumb and a finger on it
# in 68% of the steps from a pre-grasp start, true poses, nominal physics) and pushes the arm down
# (mean z action -1.0) instead of lifting: 0% in both flashlight cells. Its grasp point stays ~4 cm
# from the intent's target, where the lift terms (lift_requires_intent) may pay nothing. This warm
# start drops the intent gate and restarts the flashlight-aimed pre-grasp curriculum; lifting the
# flashlight within the probe's budget says the gate (the grasp location), not the grip, blocks it.
# Result (2.5 M env steps, to 20.0 M): no. Validation flashlight task success stayed 0.0 in both
# cells; without the gate the bulb's handoff is lifted by the glass (success 1.0, task success 0).
# From a pre-grasp start with the randomization off, the flashlight's use cell still grasps in 58% of
# the steps with the z action at -1.0. Forcing z to +1 five steps after a grasp begins lifts 1 of 24
# flashlight episodes (mean highest lift 5 cm) against 1 of 24 by the policy's own actions: the grasp
# it closes does not hold the flashlight, so what blocks it is where and how the hand closes, not
# the lift's reward.
#   python -m training.train --config training/configs/probes/paper_policy_flashlight_no_intent_gate.yaml \
#       --run-dir runs/probes/paper_policy_flashlight_no_intent_gate
base: ../../runs_saved/paper_policy_target_centred/train.yaml   # the recipe as that run trained it (starts centred on the target)
init_from: runs/paper_policy_target_centred/checkpoints/iter_002137
total_env_steps: 20000000
stages:
  - from_env_steps: 5939200
    env:
      reward:
        height_requires_clearance: true
  - from_env_steps: 17500000
    env:
      reward:
        lift_requires_intent: false
      start_curriculum:
        pregrasp_fraction: 0.6
        anneal_start_env_steps: 17500000
        anneal_env_steps: 2500000
        height_range_m: [0.005, 0.05]
        object_scale:
          hammer: 0.3
          flashlight: 2.0
          light_bulb: 1.0
