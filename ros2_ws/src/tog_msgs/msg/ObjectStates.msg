# Poses and velocities of the scene objects. Published on /objects.

std_msgs/Header header              # frame_id: base_link (robot base frame); stamp = /joint_states stamp of the same step
string[] names                      # hammer | flashlight | light_bulb
geometry_msgs/Pose[] poses          # object frame in the robot base frame: position in m, orientation x-y-z-w
geometry_msgs/Twist[] twists        # object frame velocity in the robot base frame: m/s and rad/s
