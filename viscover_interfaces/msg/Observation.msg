# What one robot's camera saw from one pose.
std_msgs/Header header            # stamp: when it was taken; frame_id: the map frame
uint32 robot_id                   # 0..robots-1
uint32 step                       # the robot's observation counter, from 0
geometry_msgs/Pose camera_pose    # robot pose on the ground plane (x, y, yaw as a z-rotation), map frame
float64 distance_m                # the robot's odometer (distance travelled) when it was taken [m]
float64 turning_rad               # the robot's total turning when it was taken [rad]
sensor_msgs/PointCloud2 points    # visible features: x, y, z float32 [m, map] and index int32 (scene point, -1 if none)
Signature signature               # by the robot's key (msg/Signature.msg)
