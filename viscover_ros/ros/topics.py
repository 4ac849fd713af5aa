"""The topics of a viscover graph, by name and type (what a run records and a bridge serves)."""


def recorded_topics(robots):
    """Return [(topic, type)] of every topic a run records (every topic the graph publishes)."""
    topics = [('/map', 'nav_msgs/msg/OccupancyGrid'),
              ('/scene/points', 'sensor_msgs/msg/PointCloud2'),
              ('/coverage/voxels', 'sensor_msgs/msg/PointCloud2'),
              ('/coverage/stats', 'viscover_interfaces/msg/CoverageStats'),
              ('/coverage/markers', 'visualization_msgs/msg/MarkerArray'),
              ('/observations', 'viscover_interfaces/msg/Observation'),
              ('/tf', 'tf2_msgs/msg/TFMessage'),
              ('/tf_static', 'tf2_msgs/msg/TFMessage')]
    for r in range(robots):
        ns = f'/robot_{r}'
        topics += [(f'{ns}/odom', 'nav_msgs/msg/Odometry'),
                   (f'{ns}/ground_truth', 'nav_msgs/msg/Odometry'),
                   (f'{ns}/plan', 'nav_msgs/msg/Path'),
                   (f'{ns}/nav_status', 'viscover_interfaces/msg/NavStatus'),
                   (f'{ns}/navigate_to_pose/_action/status', 'action_msgs/msg/GoalStatusArray'),
                   (f'{ns}/explorer_state', 'viscover_interfaces/msg/ExplorerState'),
                   (f'{ns}/observations_sent', 'std_msgs/msg/UInt32')]
    return topics
