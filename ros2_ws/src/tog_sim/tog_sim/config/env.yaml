# The graph's EnvConfig (sim, osc and the grasp node load it by default): the env the shipped
# policy was trained in (training/configs/paper_policy.yaml's env section) minus the reward weights,
# the curriculum and the randomization (the graph reports success and distances, it does not train).
# A checkpoint whose fingerprint differs from this env is refused by the grasp node, naming the field.
observation: paper                # the paper's observation: no grasp point, the intent tells where to grasp
physics:
  objects_at_rest: true           # each object spawns in the pose it settles in on the table
hand_action_mode: vae
stand_in_latent_dim: 2
observe_object_category: true
targets_path: package://tog_synergy/artifacts/targets.json
