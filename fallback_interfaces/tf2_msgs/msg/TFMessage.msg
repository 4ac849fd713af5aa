# Transforms of the tf2 tree, as /tf and /tf_static carry them (tf2_msgs/msg/TFMessage).
geometry_msgs/TransformStamped[] transforms
