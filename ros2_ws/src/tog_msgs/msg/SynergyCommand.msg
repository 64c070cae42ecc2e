# A hand command in the synergy (latent) space, decoded into 16 finger joint targets
# by the synergy decoder node. Published on /hand/synergy_cmd.

std_msgs/Header header  # stamp copied from the /joint_states message this command answers
float32[] latent        # latent point, in the synergy model's own units; length = latent dim
float32[] condition     # conditioning vector (e.g. object one-hot); empty when unconditioned
uint64 step             # control step index within the episode
