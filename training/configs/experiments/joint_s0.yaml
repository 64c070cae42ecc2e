# The paper's experiment under the imitation recipe. Action space: 16 finger joint targets (no synergy), seed 0.
# Everything not set here, the 2 M env-step budget included, comes from the imitation recipe (base). All arms: python -m training.experiments_imitation
# One arm: python -m training.train --config training/configs/experiments/joint_s0.yaml --run-dir runs/experiments/joint_s0
base: ../imitation.yaml
env:
  hand_action_mode: joint
seed: 0
demos:
  # The scripted demonstrator's offsets swept in this arm's own action space, as the recipe's
  # own were in its (same procedure, sweep seeds 900000 on):
  #   python -m training.sweep_scripted --config training/configs/experiments/joint_s0.yaml --refine-below 0.75
  scripted_offsets:
    hammer/use: [0, -0.02, -0.012]      # sweep score 1.00, neighbourhood 0.94
    hammer/handoff: [-0.02, -0.02, -0.02]  # sweep score 1.00, neighbourhood 0.67
    flashlight/use: [0, -0.02, -0.02]   # sweep score 1.00, neighbourhood 1.00
    flashlight/handoff: [0, -0.02, -0.02]  # sweep score 1.00, neighbourhood 1.00
    light_bulb/use: [0.01, 0.01, -0.02] # sweep score 1.00, neighbourhood 1.00
    light_bulb/handoff: [0.02, -0.02, -0.012]  # sweep score 0.50, neighbourhood 0.28
