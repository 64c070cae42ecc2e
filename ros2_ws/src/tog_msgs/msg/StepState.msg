# One control step of the sim for a policy: the /joint_states, /objects and /episode_status of
# one stamp in one message, published on /tog/step_state before those three (which stay
# published for every other subscriber). A policy takes one message per step instead of three
# and joins nothing. Not recorded in episode bags: it repeats what they hold.

sensor_msgs/JointState joint_state   # header.stamp = the step's sim time; the stamp commands copy
tog_msgs/ObjectStates objects        # same stamp
tog_msgs/EpisodeStatus status        # same stamp
