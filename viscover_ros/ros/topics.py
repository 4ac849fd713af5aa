"""The topics of a viscover graph, by name and type (what a run records and a bridge serves).

The team's topics are of two kinds: the shared ones (/map, /coverage/*, /tf, ...) and each
robot's own, ``/robot_<i>/<name>`` for every robot i. A robot may join a running team (it is
not in the launcher's count), so the recorder and the Foxglove bridge follow ROBOT_TOPIC in the
graph rather than a fixed list: robot_patterns and robot_topic_name tell which of the graph's names
are a robot's.
"""

import re

ROBOT_TOPIC = re.compile(r'/robot_(0|[1-9][0-9]*)(/.+)')  # /robot_<i>/<name>: i, /<name>

SHARED_TOPICS = (('/map', 'nav_msgs/msg/OccupancyGrid'),
                 ('/scene/points', 'sensor_msgs/msg/PointCloud2'),
                 ('/coverage/voxels', 'sensor_msgs/msg/PointCloud2'),
                 ('/coverage/stats', 'viscover_interfaces/msg/CoverageStats'),
                 ('/coverage/markers', 'visualization_msgs/msg/MarkerArray'),
                 ('/observations', 'viscover_interfaces/msg/Observation'),
                 ('/tf', 'tf2_msgs/msg/TFMessage'),
                 ('/tf_static', 'tf2_msgs/msg/TFMessage'))

# every robot's own topics, relative to its namespace /robot_<i>
ROBOT_TOPICS = (('odom', 'nav_msgs/msg/Odometry'),
                ('ground_truth', 'nav_msgs/msg/Odometry'),
                ('plan', 'nav_msgs/msg/Path'),
                ('nav_status', 'viscover_interfaces/msg/NavStatus'),
                ('navigate_to_pose/_action/status', 'action_msgs/msg/GoalStatusArray'),
                ('explorer_state', 'viscover_interfaces/msg/ExplorerState'),
                ('observations_sent', 'std_msgs/msg/UInt32'))


# a decentralised robot's too: its own coverage_controller's map and what it tells its peers
PEER_ROBOT_TOPICS = (('map', 'nav_msgs/msg/OccupancyGrid'),
                     ('coverage/voxels', 'sensor_msgs/msg/PointCloud2'),
                     ('coverage/stats', 'viscover_interfaces/msg/CoverageStats'),
                     ('coverage/markers', 'visualization_msgs/msg/MarkerArray'),
                     ('peers/out', 'viscover_interfaces/msg/PeerMessage'),
                     ('peers/in', 'viscover_interfaces/msg/PeerMessage'))


# a decentralised team's shared topics besides SHARED_TOPICS: radio_sim's reports, one
# DiagnosticStatus named RADIO_STATUS (its keys: located, delivered, lost, dropped, queued)
DECENTRALISED_TOPICS = (('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),)
RADIO_STATUS = 'radio_sim'  # name and hardware_id of radio_sim's DiagnosticStatus


def robot_topics(robot, decentralised=False):
    """Return [(topic, type)] of robot ``robot``'s own topics (absolute names); with
    ``decentralised``, its coverage_controller's and its peer traffic too."""
    names = ROBOT_TOPICS + (PEER_ROBOT_TOPICS if decentralised else ())
    return [(f'/robot_{int(robot)}/{name}', type_name) for name, type_name in names]


def recorded_topics(robots, decentralised=False):
    """Return [(topic, type)] of every topic a run of ``robots`` robots records (every topic the
    graph publishes); a robot that joins later adds its robot_topics. With ``decentralised``,
    the radio's /diagnostics and every robot's coverage node and peer traffic too."""
    topics = list(SHARED_TOPICS) + list(DECENTRALISED_TOPICS if decentralised else ())
    for r in range(robots):
        topics += robot_topics(r, decentralised)
    return topics


def robot_patterns(topics):
    """Return {'/<name>': type} of the per-robot topics among [(topic, type)] ``topics`` (the
    names any robot's /robot_<i>/<name> of the same kind is followed by)."""
    out = {}
    for topic, type_name in topics:
        m = ROBOT_TOPIC.fullmatch(topic)
        if m is not None:
            out[m.group(2)] = type_name
    return out


def robot_topic_name(topic):
    """Return '/<name>' of the robot topic /robot_<i>/<name> (None for any other topic)."""
    m = ROBOT_TOPIC.fullmatch(topic)
    return None if m is None else m.group(2)
