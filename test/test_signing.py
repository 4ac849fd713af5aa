"""Signed team traffic: the scheme (util/signing.py), the keys (util/keys.py) and the messages'
canonical encoding (ros/signing.py), each rule checked by a case that breaks it."""

import os
import stat

import pytest

from helpers import FakeClock
from viscover_ros.util import keys, signing
from viscover_ros.util.errors import ConfigError

KEY = bytes(range(32))


def signed(key, data, stamp):
    return stamp, signing.mac(key, data, stamp)


def test_a_signers_timestamps_grow_even_when_its_clock_stands_still_or_goes_back():
    clock = FakeClock(1.8e9)
    s = signing.Signer(KEY, clock)
    stamps = [s.stamp() for _ in range(3)]
    clock.t -= 10.0  # the wall clock stepped back
    stamps += [s.stamp() for _ in range(3)]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert stamps[0] == signing.ticks(1.8e9)


def test_the_verifier_takes_a_signed_message_once_and_refuses_every_other_case():
    clock = FakeClock(1.8e9)
    v = signing.Verifier(lambda r: keys.derive(KEY, r) if r < 4 else None, 60.0, clock)
    k1 = keys.derive(KEY, 1)
    ts = signing.ticks(clock())
    assert v.check('observation', 1, *signed(k1, b'view', ts), b'view') is None
    assert v.check('observation', 1, *signed(k1, b'view', ts), b'view') == signing.REPLAYED
    assert v.check('observation', 1, *signed(k1, b'v2', ts - 1), b'v2') == signing.REPLAYED
    assert v.check('observation', 1, 0, signing.NO_MAC, b'view') == signing.UNSIGNED
    assert v.check('observation', 9, *signed(k1, b'x', ts + 1), b'x') == signing.UNKNOWN_KEY
    # another robot's key, a changed message, a changed timestamp: none verifies
    k2 = keys.derive(KEY, 2)
    assert v.check('observation', 1, *signed(k2, b'x', ts + 1), b'x') == signing.BAD_SIGNATURE
    stamp, mac = signed(k1, b'view', ts + 1)
    assert v.check('observation', 1, stamp, mac, b'vieW') == signing.BAD_SIGNATURE
    assert v.check('observation', 1, stamp + 1, mac, b'view') == signing.BAD_SIGNATURE
    # a stream of its own per kind and robot: the same timestamp elsewhere is new
    assert v.check('state', 1, *signed(k1, b'view', ts), b'view') is None
    # stale: signed longer ago than the window (a replay to a node that restarted)
    old = signing.ticks(clock() - 61.0)
    fresh = signing.Verifier(lambda r: k1, 60.0, clock)
    assert fresh.check('observation', 1, *signed(k1, b'o', old), b'o') == signing.STALE
    assert fresh.check('observation', 1, *signed(k1, b'o', old + 2 * signing.TICKS), b'o') \
        is None


def test_a_forgery_does_not_move_the_stream_ahead_of_the_real_sender():
    v = signing.Verifier(lambda r: KEY, 60.0, FakeClock(1.8e9))
    ts = signing.ticks(1.8e9)
    far = ts + 10**9
    assert v.check('next_goal', 0, far, bytes(32), b'forged') == signing.BAD_SIGNATURE
    assert v.check('next_goal', 0, *signed(KEY, b'real', ts), b'real') is None


def test_parts_are_length_prefixed_so_no_two_splits_give_one_mac():
    assert signing.mac(KEY, (b'ab', b'c'), 5) != signing.mac(KEY, (b'a', b'bc'), 5)
    assert signing.mac(KEY, (b'ab', b'c'), 5) == signing.mac(KEY, (bytearray(b'ab'),
                                                                   memoryview(b'c')), 5)


def test_robot_keys_derive_from_the_team_key_and_a_robot_key_holds_only_its_robot():
    team = keys.Keyring('team', KEY)
    assert len({team.key_for(r) for r in range(64)}) == 64
    assert team.key_for(3) == keys.derive(KEY, 3) != KEY
    robot = keys.Keyring('robot', keys.derive(KEY, 3), 3)
    assert robot.key_for(3) == team.key_for(3)
    assert robot.key_for(2) is None and not robot.holds(4) and robot.holds(3)


def test_key_files_are_private_never_overwritten_and_read_back(tmp_path):
    folder = tmp_path / 'keys'
    team = keys.write_team(folder, range(3))
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    for name in ('team.key', 'robot_0.key', 'robot_2.key'):
        assert stat.S_IMODE((folder / name).stat().st_mode) == 0o600
    assert keys.load(folder / 'team.key').key == team
    r2 = keys.load(folder / 'robot_2.key')
    assert (r2.kind, r2.robot, r2.key) == ('robot', 2, keys.derive(team, 2))
    before = (folder / 'robot_2.key').read_bytes()
    with pytest.raises(ConfigError, match='robot_2.key: exists'):
        keys.write_robot(folder, keys.new_team_key(), 2)
    with pytest.raises(ConfigError, match='team.key: exists'):
        keys.write_team(folder)
    assert (folder / 'robot_2.key').read_bytes() == before
    assert not [p for p in folder.iterdir() if p.name.startswith('.')]  # no temporary left


@pytest.mark.parametrize('mode', [0o640, 0o604, 0o620, 0o602, 0o644])
def test_a_key_file_others_may_read_or_write_is_refused(tmp_path, mode):
    keys.write_team(tmp_path / 'k')
    path = tmp_path / 'k' / 'team.key'
    os.chmod(path, mode)
    with pytest.raises(ConfigError, match=r'team.key: the key file may be read or written by '
                                          r'other users .*chmod 600'):
        keys.load(path)


@pytest.mark.parametrize('text, why', [
    ('kind: team\nkey: abcd\n', 'key: 64 hex digits'),
    ('kind: team\nkey: ' + 'zz' * 32 + '\n', 'key: 64 hex digits'),
    ('kind: boss\nkey: ' + 'ab' * 32 + '\n', 'not a viscover key file'),
    ('- a list\n', 'not a viscover key file'),
    ('kind: robot\nkey: ' + 'ab' * 32 + '\n', 'robot: a robot id'),
    ('kind: robot\nrobot: -1\nkey: ' + 'ab' * 32 + '\n', 'robot: a robot id'),
])
def test_a_file_that_is_not_a_key_file_is_refused_naming_it(tmp_path, text, why):
    path = tmp_path / 'x.key'
    path.write_text(text)
    os.chmod(path, 0o600)
    with pytest.raises(ConfigError, match=f'x.key: {why}'):
        keys.load(path)


# ------------------------------------------------------------------ the messages


def _messages():
    """Every signed message type, with each of its fields set to something."""
    from builtin_interfaces.msg import Time
    import numpy as np

    from viscover_interfaces.msg import ExplorerState, Observation, ObservationAck
    from viscover_interfaces.srv import NextGoal, Stop
    from viscover_ros.ros import convert

    obs = Observation(robot_id=1, step=4, distance_m=2.5, turning_rad=0.5)
    obs.header.frame_id = 'map'
    obs.camera_pose = convert.pose_msg(1.0, 2.0, 0.3)
    obs.points = convert.points_cloud(np.arange(12.0).reshape(4, 3), np.arange(4), 'map',
                                      obs.header.stamp)
    req = NextGoal.Request(robot_id=1, observations_sent=4, previous_goal_failed=True,
                           previous_goal_failure='stuck', stopped='')
    req.pose = convert.pose_stamped(1.0, 2.0, 0.3, 'map', Time(sec=5, nanosec=7))
    resp = NextGoal.Response(success=True, message='ok', utility=1.5, reward=2.0,
                             move_cost=0.5, travel_m=0.4, candidates=9)
    resp.goal = convert.pose_stamped(3.0, 4.0, 0.1, 'map', Time(sec=6))
    return [obs, req, resp, ExplorerState(robot_id=1, state='running; observations 4'),
            ObservationAck(robot_id=1, next_step=3, received_until=5, missing=[3]),
            Stop.Request(reason='duration', robot_id=1)]


def _leaves(msg, path=()):
    """Yield (path, value) of every primitive, string and sequence field of ``msg``."""
    for name in msg.get_fields_and_field_types():
        if name == 'signature' and not path:
            continue
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            yield from _leaves(value, path + (name,))
        else:
            yield path + (name,), value


def _changed(value):
    import array

    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value + 0.5
    if isinstance(value, str):
        return value + 'x'
    if isinstance(value, array.array):
        out = array.array(value.typecode, value)
        out.append(1)
        return out
    if isinstance(value, list):
        return value + value[:1] if value else None
    if hasattr(value, 'dtype'):
        out = value.copy()
        out.flat[0] = out.flat[0] + 1
        return out
    return None


@pytest.mark.parametrize('index', range(6))
def test_every_field_of_a_signed_message_is_covered_by_its_signature(index):
    """A change to any one field (at any depth) makes the signature fail; a copy that went
    through CDR and back verifies (the encoding does not depend on the process)."""
    import copy

    from rclpy.serialization import deserialize_message, serialize_message

    from viscover_ros.ros.signing import TeamSigning

    team = keys.Keyring('team', KEY)
    msg = _messages()[index]
    TeamSigning(team).sign(msg, 1)
    back = deserialize_message(serialize_message(msg), type(msg))
    assert TeamSigning(team).check(back, 'x', 1) is None
    changes = 0
    for path, value in _leaves(msg):
        new = _changed(value)
        if new is None:
            continue
        forged = copy.deepcopy(msg)
        holder = forged
        for name in path[:-1]:
            holder = getattr(holder, name)
        setattr(holder, path[-1], new)
        assert TeamSigning(team).check(forged, 'x', 1) == signing.BAD_SIGNATURE, path
        changes += 1
    assert changes >= 2


def test_an_answer_verifies_only_for_the_request_it_was_signed_for():
    from viscover_interfaces.srv import NextGoal
    from viscover_ros.ros.signing import mac_of, TeamSigning

    team = keys.Keyring('team', KEY)
    controller, robot = TeamSigning(team), TeamSigning(keys.Keyring('robot',
                                                                    keys.derive(KEY, 1), 1))
    first, second = NextGoal.Request(robot_id=1), NextGoal.Request(robot_id=1)
    robot.sign(first, 1)
    robot.sign(second, 1)
    answer = controller.sign(NextGoal.Response(success=True, message='ok'), 1, mac_of(first))
    assert robot.check(answer, 'answer', 1, mac_of(second)) == signing.BAD_SIGNATURE
    assert robot.check(answer, 'answer', 1, mac_of(first)) is None


def test_signing_on_without_a_key_file_is_a_configuration_error_and_off_takes_all():
    from viscover_interfaces.msg import ExplorerState
    from viscover_ros.ros.signing import TeamSigning

    with pytest.raises(ConfigError, match='signing is on and key_file is empty'):
        TeamSigning.from_params({'signing': True, 'key_file': '', 'signing_window': 60.0})
    off = TeamSigning.from_params({'signing': False, 'key_file': '', 'signing_window': 60.0})
    msg = off.sign(ExplorerState(robot_id=1, state='x'), 1)
    assert msg.signature.timestamp == 0 and off.check(msg, 'state', 1) is None


def test_with_ros_security_enabled_the_launcher_gives_each_node_its_enclave(tmp_path):
    """SROS2 beneath the signing: with ROS_SECURITY_ENABLE=true in its environment the
    launcher starts every node in its enclave (/viscover/<node>, /viscover/robot_<i>/<node>);
    without it, none (rcl would refuse an enclave the keystore lacks)."""
    from viscover_ros.core import params as P
    from viscover_ros.launch.launcher import Launcher

    values = P.resolve(overrides={'robots': 2})
    for env, want in (({'ROS_SECURITY_ENABLE': 'true'}, True), ({}, False)):
        launcher = Launcher(tmp_path / 'scene', values, tmp_path / 'run', 5, env=env)
        launcher.graph.starts = [(0.0, 0.0, 0.0)] * 2
        args = {(n, r): launcher.ros_args(n, r) for n, r in
                (('coverage_controller', None), ('camera_sim', None), ('explorer', 1))}
        enclaves = {k: a[a.index('--enclave') + 1] for k, a in args.items() if '--enclave' in a}
        assert enclaves == ({('coverage_controller', None): '/viscover/coverage_controller',
                             ('camera_sim', None): '/viscover/camera_sim',
                             ('explorer', 1): '/viscover/robot_1/explorer'} if want else {})
