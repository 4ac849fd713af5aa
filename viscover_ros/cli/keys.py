"""``viscover keys``: the secret keys of a team whose traffic is signed (util/keys.py)."""

from pathlib import Path

from viscover_ros.util import keys
from viscover_ros.util.errors import ViscoverError

HELP = "make the keys that sign a team's traffic (a hand-started or real team)"
DESCRIPTION = (
    'Make a team key (DIR/team.key) and the key files of robots 0..N-1 (DIR/robot_<i>.key), '
    'mode 0600 in a folder of mode 0700; or, with --team, the key file of robots that join a '
    'team whose key exists. The coverage_controller and camera_sim take the team key '
    "(-p key_file:=DIR/team.key), each explorer and observation_adapter its robot's own. No "
    'existing key file is ever overwritten. viscover launch makes these itself in its run '
    'folder (RUN/keys).')


def add_arguments(parser):
    parser.add_argument('--out', required=True, metavar='DIR',
                        help='folder of the key files (made, mode 0700, when missing)')
    parser.add_argument('--robots', type=int, default=None, metavar='N',
                        help='key files of robots 0..N-1 (default: none with --team, else 2)')
    parser.add_argument('--robot', type=int, action='append', default=[], metavar='I',
                        help='the key file of robot I too (repeatable): a robot that joins')
    parser.add_argument('--team', metavar='FILE',
                        help="an existing team key: derive the robots' keys from it instead "
                             'of making a new team key')


def main(args):
    n = args.robots if args.robots is not None else (0 if args.team else 2)
    if n < 0 or any(r < 0 for r in args.robot):
        raise ViscoverError('--robots/--robot: robot ids are integers >= 0')
    robots = sorted(set(range(n)) | set(args.robot))
    out = Path(args.out)
    if args.team:
        team = keys.load(args.team)
        if team.kind != 'team':
            raise ViscoverError(f'{args.team}: a robot key; --team needs the team key')
        out.mkdir(mode=0o700, parents=True, exist_ok=True)
        made = [keys.write_robot(out, team.key, r) for r in robots]
    else:
        keys.write_team(out, robots)
        made = [out / keys.TEAM_FILE] + [out / keys.robot_file(r) for r in robots]
    for path in made:
        print(f'wrote {path}')
    return 0
