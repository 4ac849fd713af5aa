"""The parameters of a decentralised team (core.peers), its radio (core.radio) and the roles.

Part of the one parameter schema (core/params.py takes them into PARAMS): the team mode is
read by the launcher, the headless runner and the coverage controller; the radio by radio_sim
and the headless runner (each simulates it between the robots from their true poses); the
roles by the coverage controller.
"""

from viscover_ros.core.fusion import AREA, QUALITY
from viscover_ros.core.schema import CONTROLLER, Param, RADIO, SHARED
from viscover_ros.util.errors import ConfigError

TEAM_MODES = ('central', 'decentralised')
ROLES = (AREA, QUALITY)


def parse_roles(text):
    """Return the roles (tuple of ROLES) of a ``roles`` value ('area,quality'), or raise
    ConfigError naming the one that is not a role."""
    roles = tuple(r.strip() for r in str(text).split(','))
    for r in roles:
        if r not in ROLES:
            raise ConfigError(f'parameter roles: {r!r} is not a role (one of '
                              f'{", ".join(ROLES)}, separated by commas)')
    return roles

PEER_PARAMS = (
    Param('roles', CONTROLLER, AREA,
          "each robot's role, comma-separated, taken in turn (robot i the (i mod k)-th of k): "
          "area: eq. 13's gain, unseen voxels and the coverage of seen ones (the paper's); "
          'quality: the coverage of voxels already seen only, towards lim_cov (surfaces seen '
          'from one side), a mixed team with area', max_chars=4096),
    Param('team_mode', SHARED, 'central',
          "central: one coverage controller fuses every robot's views and decides for all; "
          'decentralised: each robot keeps its own map and planner and exchanges views and '
          'goals with the peers its radio reaches (strategy coordinated, or coordinated_plus '
          "to share goals as reservations; docs/design.md, \"Decentralised coverage\")", '',
          choices=TEAM_MODES),
    Param('radio_range', RADIO, 50.0,
          'decentralised: robots farther apart than this do not hear each other (0: none '
          'does, each robot alone; a range beyond the scene: unlimited)', 'm', 0.0),
    Param('radio_blocking', RADIO, False,
          'decentralised: an occupied cell of the map on the line between two robots blocks '
          'their radio'),
    Param('radio_loss', RADIO, 0.0,
          'decentralised: probability that a message is lost on its way to one peer', '', 0.0,
          1.0, hi_open=True),
    Param('radio_latency', RADIO, 0.0,
          'decentralised: delay of every message, on top of its transmission time', 's', 0.0),
    Param('radio_bandwidth', RADIO, 0.0,
          "decentralised: what a robot's radio sends a second; its messages queue behind each "
          'other (0: unlimited)', 'bytes/s', 0.0),
)
