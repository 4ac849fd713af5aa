"""What a parameter of viscover is: its section, type, range, and where a live change reaches.

core/params.py lists the parameters; this module is the machinery they are made of. A
``Param`` checks a value (type, range, choices) and says it with the range in the message. A
parameter that may change in a running node names the component that takes the change
(``applies``): the node routes a change there and nowhere else, and test_live_params.py changes
every such parameter on a running controller and checks that the component it names saw it,
and only that one. A parameter without ``applies`` is read-only in a running node.

A string parameter holds at most ``max_chars`` characters (MAX_STRING_CHARS, a path's PATH_MAX,
unless it says otherwise). A frame id (``name_rule`` FRAME) follows the rules of a ROS 2 name
as tf2 takes a frame id: tokens of letters, digits and underscores, none starting with a digit,
joined by single slashes, no leading or trailing slash (tf2 refuses a leading one), at most
MAX_FRAME_CHARS; a frame prefix (FRAME_PREFIX) is empty or such tokens each followed by a slash.
"""

from dataclasses import dataclass, fields, replace
from enum import StrEnum
import math
import re

from viscover_ros.util.errors import ConfigError

SHARED = '/**'
CONTROLLER = 'coverage_controller'
CAMERA = 'camera_sim'
DIFFDRIVE = 'diffdrive_sim'
EXPLORER = 'explorer'
RECORDER = 'recorder'
ADAPTER = 'observation_adapter'
FOXGLOVE = 'foxglove_bridge'
LIFECYCLE_MANAGER = 'lifecycle_manager'
RADIO = 'radio_sim'
LAUNCHER = 'launcher'
SCENE_BUILD = 'scene_build'
SECTIONS = (SHARED, CONTROLLER, CAMERA, DIFFDRIVE, EXPLORER, RECORDER, ADAPTER, FOXGLOVE,
            LIFECYCLE_MANAGER, RADIO, LAUNCHER, SCENE_BUILD)
# the ROS nodes
NODE_SECTIONS = (CONTROLLER, CAMERA, DIFFDRIVE, EXPLORER, RECORDER, ADAPTER, FOXGLOVE,
                 LIFECYCLE_MANAGER, RADIO)

MAX_STRING_CHARS = 4096  # [characters] of a string parameter: PATH_MAX for a path
MAX_FRAME_CHARS = 255  # [characters] of a frame id, prefix included (rmw's name length)
FRAME = 'frame'  # Param.name_rule: a frame id as tf2 takes it
FRAME_PREFIX = 'frame_prefix'  # Param.name_rule: empty, or frame-id tokens each ending in '/'
TOKEN = r'[A-Za-z_][A-Za-z0-9_]*'  # one token of a ROS 2 name
NAME_RULES = {FRAME: re.compile(rf'{TOKEN}(?:/{TOKEN})*'),
              FRAME_PREFIX: re.compile(rf'(?:{TOKEN}/)*')}
NAME_RULE_TEXT = {FRAME: 'a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /',
                  FRAME_PREFIX: "'' or frame-id tokens each ending in /"}


class Applies(StrEnum):
    """The component of a node that takes a live change of a parameter (Param.applies)."""

    PLANNER = 'planner'  # core.planner.Planner: the core controller builds a new one
    CONTROLLER = 'controller'  # core.controller.CoverageController, from its next decision
    TEAM = 'team'  # core.team.Team: who may join, when a silent robot is lost
    REQUESTS = 'requests'  # core.requests.RequestQueue: how long a request waits for its view
    CHECKPOINTS = 'checkpoints'  # the controller node's checkpoints (controller_durability)
    SENDERS = 'senders'  # ros.observation_sender: the observation senders' resends
    BODY = 'body'  # sim.motion.Body of diffdrive_sim: from the next goal on
    NODE = 'node'  # the node itself: a timer it makes again, or a value it reads at each use


def section_key(section):
    """Return the key of a section in the old per-node layout: nodes match in any namespace
    ('/**/name'), the others by their name (still read by load_yaml, no longer written)."""
    return f'/**/{section}' if section in NODE_SECTIONS else section


def key_section(key):
    """Return the section of a params-file key ('/**/explorer', 'explorer', '/**', ...)."""
    name = key[4:] if key.startswith('/**/') else key.lstrip('/') if key != SHARED else key
    return name if name in SECTIONS else None


@dataclass(frozen=True)
class Param:
    """One parameter: its YAML section, default, unit, allowed range and meaning.

    applies: the component a change in a running node reaches (Applies), None when the
    parameter is read-only there (scene, voxel size, team layout, frames, ...).
    """

    name: str
    section: str
    default: object
    description: str
    unit: str = ''
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    applies: Applies | None = None
    numbers_as_text: bool = False  # a str parameter that takes an integer as its text (-p x:=1)
    max_chars: int = MAX_STRING_CHARS  # [characters] a str parameter may hold
    name_rule: str | None = None  # FRAME or FRAME_PREFIX: a str parameter that is a ROS name

    @property
    def live(self):
        """Return True when the parameter may change in a running node."""
        return self.applies is not None

    @property
    def kind(self):
        """Return the Python type of the parameter (bool, int, float or str)."""
        return type(self.default)

    def range_text(self):
        """Return the allowed values as text, e.g. ``(0, 180)`` or ``one of a, b``."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.name_rule:
            return NAME_RULE_TEXT[self.name_rule]
        if self.kind is str:
            return f'up to {self.max_chars} characters'
        if self.lo is None and self.hi is None:
            return 'any' if self.kind is not bool else 'true or false'
        left = '(' if self.lo_open else '['
        right = ')' if self.hi_open or self.hi is None else ']'
        lo = '-inf' if self.lo is None else fmt_number(self.lo)
        hi = 'inf' if self.hi is None else fmt_number(self.hi)
        return f'{left}{lo}, {hi}{right}'

    def check(self, value):
        """Return ``value`` converted to this parameter's type, or raise ConfigError."""
        value = self._typed(value)
        if self.choices and value not in self.choices:
            raise ConfigError(
                f'parameter {self.name}: {_short(repr(value))} is not {self.range_text()}')
        if self.kind in (int, float):
            lo, hi = self.lo, self.hi
            bad_lo = lo is not None and (value <= lo if self.lo_open else value < lo)
            bad_hi = hi is not None and (value >= hi if self.hi_open else value > hi)
            if bad_lo or bad_hi:
                raise ConfigError(
                    f'parameter {self.name}: {value!r} is outside the allowed range '
                    f'{self.range_text()}' + (f' [{self.unit}]' if self.unit else ''))
        return value

    def _typed(self, value):
        """Return ``value`` as this parameter's type (an integral float for an int, an int
        for a float, an int for a numbers_as_text string), or raise ConfigError."""
        kind = self.kind
        if kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f'parameter {self.name}: expected true or false, got {value!r}')
            return value
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    return int(value)
                raise ConfigError(
                    f'parameter {self.name}: expected an integer in {self.range_text()}, '
                    f'got {value!r}')
            return value
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(
                    f'parameter {self.name}: expected a number in {self.range_text()}, '
                    f'got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f'parameter {self.name}: must be finite, got {value!r}')
            return value
        if self.numbers_as_text and isinstance(value, int) and not isinstance(value, bool):
            value = str(value)
        if not isinstance(value, str):
            raise ConfigError(f'parameter {self.name}: expected a string, got '
                              f'{_short(repr(value))}')
        return self._checked_text(value)

    def _checked_text(self, value):
        """Return the string ``value`` if its length and, for a ROS name, its form are right;
        raise ConfigError otherwise (the message quotes at most SHOWN characters of it)."""
        most = MAX_FRAME_CHARS if self.name_rule else self.max_chars
        if len(value) > most:
            raise ConfigError(f'parameter {self.name}: {len(value)} characters, more than '
                              f'{most}')
        if self.name_rule and not NAME_RULES[self.name_rule].fullmatch(value):
            raise ConfigError(f'parameter {self.name}: {_short(repr(value))} is not '
                              f'{NAME_RULE_TEXT[self.name_rule]}')
        return value


SHOWN = 80  # [characters] of a refused value an error message quotes


def _short(text):
    """Return ``text`` cut to SHOWN characters (an ellipsis marks the cut)."""
    return text if len(text) <= SHOWN else text[:SHOWN - 3] + '...'


def fmt_number(x):
    """Return a bound as the range text writes it: 180, not 180.0; 1e-09 as %g does."""
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f'{x:g}'


def with_changes(config, changes):
    """Return the frozen dataclass ``config`` with the parameters of ``changes`` ({name: value})
    that are its fields replaced, each converted to the type it had (0 for a float gives 0.0).

    The typed configurations (core.planner.PlannerConfig, core.controller.ControllerConfig)
    name their fields after the parameters they are built from, so a live change is had by
    name, and the names that are not theirs are left to the components that own them.
    """
    mine = {f.name for f in fields(config)} & set(changes)
    return replace(config, **{n: type(getattr(config, n))(changes[n]) for n in mine})
