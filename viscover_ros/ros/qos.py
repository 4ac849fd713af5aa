"""The QoS profiles of viscover's topics and services, each chosen on purpose (see the
comment beside each): latched data transient local, goals and observations reliable with history.
"""


from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)
STATUS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


# observations: reliable and transient local, so that a restarted controller (or one that came up
# late) receives the views it missed; it drops duplicates by (robot, step)
OBSERVATIONS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


# next_goal, both ends: what DDS keeps until the one executor thread takes it. The controller's
# requests: the default (10) lost requests of teams above 10 robots while one fusion ran. The
# explorers' responses: every explorer's client reads the controller's one reply topic, so the
# answers to the whole team pass through it, and the default dropped a busy process's own
# answer behind the others' (a 64-robot team lost calls by the thousand, each retried after
# request_timeout: docs/measurements/2026-12-16-team-scale-phase-3.md)
NEXT_GOAL = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)


# tf2's QoS: /tf as the dynamic broadcaster (reliable, volatile, depth 100), /tf_static as the
# static one (reliable, transient local, depth 1: late subscribers get the mounting at once)
TF = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE)
TF_STATIC = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


# subscribers of /tf_static must keep one message per publisher (one per robot)
TF_STATIC_SUB = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def observations_qos(depth):
    """Return the observations QoS with a history of ``depth`` messages (publisher side)."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
