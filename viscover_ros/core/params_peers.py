"""The parameters of a decentralised team (core.peers) and its radio (core.radio).

Part of the one parameter schema (core/params.py takes them into PARAMS): read by the launcher
and the headless runner, which simulates the radio between the robots from their true poses.
"""

from viscover_ros.core.schema import LAUNCHER, Param

TEAM_MODES = ('central', 'decentralised')
ROLES = ('area', 'quality')

PEER_PARAMS = (
    Param('team_mode', LAUNCHER, 'central',
          "central: one coverage controller fuses every robot's views and decides for all; "
          'decentralised: each robot keeps its own map and planner and exchanges views and '
          'goals with the peers its radio reaches (strategy coordinated, or coordinated_plus '
          "to share goals as reservations; docs/design.md, \"Decentralised coverage\")", '',
          choices=TEAM_MODES),
    Param('radio_range', LAUNCHER, 50.0,
          'decentralised: robots farther apart than this do not hear each other (0: none '
          'does, each robot alone; a range beyond the scene: unlimited)', 'm', 0.0),
    Param('radio_blocking', LAUNCHER, False,
          'decentralised: an occupied cell of the map on the line between two robots blocks '
          'their radio'),
    Param('radio_loss', LAUNCHER, 0.0,
          'decentralised: probability that a message is lost on its way to one peer', '', 0.0,
          1.0, hi_open=True),
    Param('radio_latency', LAUNCHER, 0.0,
          'decentralised: delay of every message, on top of its transmission time', 's', 0.0),
    Param('radio_bandwidth', LAUNCHER, 0.0,
          "decentralised: what a robot's radio sends a second; its messages queue behind each "
          'other (0: unlimited)', 'bytes/s', 0.0),
)
