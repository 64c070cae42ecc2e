# The post-grasp intent the policy is conditioned on.
# Published transient-local on /intention; the policy node republishes the intent in force.

uint8 USE=0        # grasp the part used to operate the tool (hammer handle, flashlight body, bulb glass)
uint8 HANDOFF=1    # grasp the part that leaves the other part free for a receiver (hammer head, ...)

std_msgs/Header header
uint8 intention    # USE or HANDOFF; any other value is warned about and ignored
string object_name # hammer | flashlight | light_bulb; empty keeps the current object
