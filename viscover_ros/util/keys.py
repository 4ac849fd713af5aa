"""The team's secret keys: made, written, read, and a robot's own derived from the team's.

A team has one secret, the team key (32 random bytes from the ``secrets`` module). Robot i's key
is HMAC-SHA-256(team key, "viscover robot key <i>"), HKDF's expand step for one block (RFC 5869)
with the robot as its info: the controller (and a launcher, and a camera simulator of the whole
team), which hold the team key, derive any robot's; a robot holds its own and can sign as no
other. Key files are small YAML files written mode 0600 and never over an existing file:

    team.key       kind: team,  key: <64 hex>
    robot_<i>.key  kind: robot, robot: <i>, key: <64 hex>

``load`` refuses a key file that other users may read or write (any of the group and other
permission bits), as ssh does a private key, and a file that is not a key file, each with a
one-line error naming it.
"""

import hashlib
import hmac
import os
from pathlib import Path
import secrets
import stat
import tempfile

from viscover_ros.util import yamlio
from viscover_ros.util.errors import ConfigError

KEY_BYTES = 32
TEAM_FILE = 'team.key'
KINDS = ('team', 'robot')
TEAM = -1  # the signer id of a node that signs with the team key itself (not as a robot)


def robot_file(robot):
    """Return the name of robot ``robot``'s key file."""
    return f'robot_{int(robot)}.key'


def new_team_key():
    """Return a fresh team key (32 random bytes)."""
    return secrets.token_bytes(KEY_BYTES)


def derive(team_key, robot):
    """Return robot ``robot``'s key (32 bytes) derived from ``team_key``."""
    return hmac.new(team_key, f'viscover robot key {int(robot)}'.encode() + b'\x01',
                    hashlib.sha256).digest()


class Keyring:
    """The keys a node holds: the team's (any robot's derived from it) or one robot's.

    kind: 'team' or 'robot'; key: bytes; robot: the robot of a robot key (None for the team).
    """

    def __init__(self, kind, key, robot=None, path=''):
        self.kind = kind
        self.key = bytes(key)
        self.robot = None if robot is None else int(robot)
        self.path = str(path)
        self._derived = {}

    def key_for(self, robot):
        """Return robot ``robot``'s key (the team key itself for TEAM), or None when this
        keyring does not hold it."""
        robot = int(robot)
        if robot == TEAM:
            return self.key if self.kind == 'team' else None
        if self.kind == 'robot':
            return self.key if robot == self.robot else None
        if robot not in self._derived:
            self._derived[robot] = derive(self.key, robot)
        return self._derived[robot]

    def holds(self, robot):
        """Return True when this keyring can sign as ``robot``."""
        return self.key_for(robot) is not None


def _text(kind, key, robot=None):
    lines = [f'# viscover {kind} key (viscover keys): a secret; keep it mode 0600',
             f'kind: {kind}']
    if robot is not None:
        lines.append(f'robot: {int(robot)}')
    lines.append(f'key: {key.hex()}')
    return '\n'.join(lines) + '\n'


def write_new(path, text):
    """Write ``text`` to ``path`` mode 0600, refusing (ConfigError) when ``path`` exists."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as f:  # mkstemp: mode 0600 from the start
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)  # never over an existing file
        except FileExistsError:
            raise ConfigError(f'{path}: exists; viscover does not overwrite a key file') \
                from None
    finally:
        os.unlink(tmp)


def write_team(folder, robots=()):
    """Make a team key in ``folder`` (team.key) and the key files of ``robots``; return the
    team key. The folder is made (mode 0700) when missing."""
    folder = Path(folder)
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    key = new_team_key()
    write_new(folder / TEAM_FILE, _text('team', key))
    for r in robots:
        write_robot(folder, key, r)
    return key


def write_robot(folder, team_key, robot):
    """Write robot ``robot``'s key file (derived from ``team_key``) into ``folder``; return
    its path."""
    path = Path(folder) / robot_file(robot)
    write_new(path, _text('robot', derive(team_key, robot), robot))
    return path


def load(path):
    """Return the Keyring of key file ``path`` (ConfigError naming it when it cannot be)."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read the key file: {exc.strerror}') from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f'{path}: the key file may be read or written by other users '
                          f'(mode {stat.S_IMODE(st.st_mode):04o}): chmod 600 it')
    doc = yamlio.load(path, 'key file')
    if not isinstance(doc, dict) or doc.get('kind') not in KINDS:
        raise ConfigError(f'{path}: not a viscover key file (kind: team or robot expected)')
    try:
        key = bytes.fromhex(str(doc.get('key', '')))
    except ValueError:
        key = b''
    if len(key) != KEY_BYTES:
        raise ConfigError(f'{path}: key: {KEY_BYTES * 2} hex digits expected')
    robot = doc.get('robot')
    if doc['kind'] == 'robot' and (not isinstance(robot, int) or isinstance(robot, bool)
                                   or robot < 0):
        raise ConfigError(f'{path}: robot: a robot id (an integer >= 0) expected')
    return Keyring(doc['kind'], key, robot if doc['kind'] == 'robot' else None, path)
