# A batch of transforms (same definition as ROS 2 Jazzy's tf2_msgs/msg/TFMessage).
geometry_msgs/TransformStamped[] transforms
