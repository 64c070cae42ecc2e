# The paper's no-category ablation by RL: the ppo_vae_d2 recipe (PPO without
# demonstrations, the four stages in one run, 17.5 M env steps) without the object-category
# one-hot, and with the object's z observed from its own resting height
# (observe_object_height_above_rest), so that the pose at rest does not give the category away
# and the paper's claim (the category helps) is tested fairly. The grasp target point stays
# observed, as in every ppo_ arm. Not trained yet (budget: about 3 h on this machine).
# python -m training.train --config training/configs/experiments/ppo_vae_d2_no_category.yaml --run-dir runs/experiments/ppo_vae_d2_no_category
base: ppo_vae_d2.yaml
env:
  observe_object_category: false
  observe_object_height_above_rest: true
