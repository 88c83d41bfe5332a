# tf2's transform message, as defined by the standard tf2_msgs package of ROS 2 Jazzy (one field).
geometry_msgs/TransformStamped[] transforms
