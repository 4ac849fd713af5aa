"""A camera's record of each robot's next view step (runs/camera_steps.py), the camera_robots
list it serves (core.params.parse_robot_ids) and where a robot's own camera finds the team's
topics (camera_sim.team_namespace): a restarted camera goes on from the recorded step, and a
file viscover did not write is never replaced."""

import json
import math
import struct

import pytest

from viscover_ros.core.params import parse_robot_ids, resolve
from viscover_ros.runs import camera_steps
from viscover_ros.util.errors import ConfigError


def test_a_robot_without_a_record_starts_at_step_0_and_goes_on_from_the_recorded_one(tmp_path):
    assert camera_steps.read(tmp_path, 2) == 0
    camera_steps.write(tmp_path, 2, 7)
    camera_steps.write(tmp_path, 2, 8)
    assert camera_steps.read(tmp_path, 2) == 8
    assert camera_steps.read(tmp_path, 1) == 0  # per robot
    assert sorted(p.name for p in (tmp_path / 'robot_2').iterdir()) == ['camera_step.json']


@pytest.mark.parametrize('text', ['not json', '{"next_step": 3}', '[]',
                                  '{"format": 1, "written_by": "someone", "robot": 0, '
                                  '"next_step": 3}'])
def test_a_file_viscover_did_not_write_is_refused_and_left_as_it_is(tmp_path, text):
    where = camera_steps.path(tmp_path, 0)
    where.parent.mkdir()
    where.write_text(text)
    with pytest.raises(camera_steps.StepFileError, match='left as it is'):
        camera_steps.read(tmp_path, 0)
    assert where.read_text() == text


def test_another_robots_record_is_refused(tmp_path):
    camera_steps.write(tmp_path, 1, 4)
    doc = json.loads(camera_steps.path(tmp_path, 1).read_text())
    camera_steps.path(tmp_path, 0).parent.mkdir()
    camera_steps.path(tmp_path, 0).write_text(json.dumps(doc))
    with pytest.raises(camera_steps.StepFileError, match='robot 0'):
        camera_steps.read(tmp_path, 0)


@pytest.mark.parametrize('text, ids', [('', ()), ('3', (3,)), ('0,2-3', (0, 2, 3)),
                                       (' 4 , 1 ', (1, 4)), (5, (5,))])
def test_camera_robots_lists_ids_and_ranges(text, ids):
    assert parse_robot_ids(text) == ids


@pytest.mark.parametrize('text', ['a', '3-1', '-1', '0,,1', '256'])
def test_a_malformed_camera_robots_is_refused_with_the_parameters(text):
    with pytest.raises(ConfigError, match='camera_robots'):
        parse_robot_ids(text)
    with pytest.raises(ConfigError, match='camera_robots'):
        resolve(overrides={'camera_robots': text})


@pytest.mark.parametrize('namespace, team', [('/', '/'), ('/robot_3', '/'),
                                             ('/fleet/robot_12', '/fleet/'),
                                             ('/fleet', '/fleet/'), ('/robot_x', '/robot_x/')])
def test_a_camera_in_a_robots_namespace_uses_the_teams_topics(namespace, team):
    pytest.importorskip('rclpy')
    from viscover_ros.ros.nodes.camera_sim import team_namespace

    assert team_namespace(namespace) == team


def _pending(step, **over):
    fields = dict(step=step, pose=(1.2345678901234567, -0.1 - 0.2, 2.0 ** -40),
                  distance=12.000000000000002, turning=math.pi * 3,
                  stamp=1_766_300_000_123_456_789, frame='map', points=417, crc32=0xFFFFFFFF)
    fields.update(over)
    return camera_steps.PendingView(**fields)


def test_the_pending_views_round_trip_bit_for_bit_in_step_order(tmp_path):
    views = [_pending(9), _pending(7, distance=float('nan'), turning=float('inf'), points=0,
                                   crc32=0), _pending(8, frame='world')]
    camera_steps.write(tmp_path, 3, 10, views)
    step, back = camera_steps.read_record(tmp_path, 3)
    assert step == 10 and camera_steps.read(tmp_path, 3) == 10
    assert [v.step for v in back] == [7, 8, 9]
    assert back[1:] == sorted(views[::2], key=lambda v: v.step)
    assert math.isnan(back[0].distance) and back[0].turning == math.inf
    assert struct.pack('<3d', *back[2].pose) == struct.pack('<3d', *views[0].pose)
    doc = json.loads(camera_steps.path(tmp_path, 3).read_text())
    assert doc['format'] == 2 and [d['step'] for d in doc['pending']] == [7, 8, 9]
    camera_steps.write(tmp_path, 3, 10)  # all acknowledged
    assert camera_steps.read_record(tmp_path, 3) == (10, [])


def test_a_format_1_file_is_still_read_as_having_no_pending_views(tmp_path):
    where = camera_steps.path(tmp_path, 1)
    where.parent.mkdir()
    where.write_text('{"format": 1, "written_by": "viscover camera_sim", "robot": 1, '
                     '"next_step": 5}\n')
    assert camera_steps.read_record(tmp_path, 1) == (5, [])
    assert camera_steps.read(tmp_path, 1) == 5


_GOOD = _pending(2).to_doc()


@pytest.mark.parametrize('pending', [
    {}, [1], [dict(_GOOD, step=-1)], [dict(_GOOD, step=True)], [dict(_GOOD, pose=[0, 0])],
    [dict(_GOOD, pose=[0, float('nan'), 0])], [dict(_GOOD, stamp_ns=1.5)],
    [dict(_GOOD, distance_m='1')], [dict(_GOOD, frame=None)], [dict(_GOOD, crc32=None)],
    [dict(_GOOD, step=5)],  # not below next_step
    [_GOOD, _GOOD],  # the same step twice
])
def test_a_record_with_pending_views_that_are_not_ones_is_refused_and_left(tmp_path, pending):
    where = camera_steps.path(tmp_path, 0)
    where.parent.mkdir()
    text = json.dumps({'format': 2, 'written_by': camera_steps.WRITTEN_BY, 'robot': 0,
                       'next_step': 5, 'pending': pending})
    where.write_text(text)
    with pytest.raises(camera_steps.StepFileError, match='left as it is'):
        camera_steps.read_record(tmp_path, 0)
    assert where.read_text() == text


def test_a_format_viscover_does_not_know_is_refused(tmp_path):
    where = camera_steps.path(tmp_path, 0)
    where.parent.mkdir()
    where.write_text('{"format": 3, "written_by": "viscover camera_sim", "robot": 0, '
                     '"next_step": 5}')
    with pytest.raises(camera_steps.StepFileError, match='left as it is'):
        camera_steps.read(tmp_path, 0)


def _camera(piazza, **over):
    from viscover_ros.core.visibility import Camera, PointVisibility

    return PointVisibility(piazza.points, Camera.from_params(resolve(overrides=over)))


def test_a_rebuilt_view_is_the_one_sent_field_by_field_and_its_points_bit_for_bit(
        tmp_path, piazza):
    """What a restarted camera sends again (camera_sim.rebuild_view from the step file) is the
    Observation it had sent: every field, the cloud's bytes included."""
    pytest.importorskip('rclpy')
    from builtin_interfaces.msg import Time

    from viscover_ros.ros.camera_views import pending_view, rebuild_view, take_view
    from viscover_ros.sim.episode import start_poses

    vis = _camera(piazza)
    sent = []
    for step, pose in enumerate(start_poses(piazza, 3, 10.0, 0)):
        pose = (pose[0] + 0.1 * step, pose[1] - 1 / 3, pose[2] + 0.7)  # floats with full bits
        stamp = Time(sec=1_766_300_000 + step, nanosec=999_999_999 - step)
        sent.append((pose, take_view(vis, piazza.points, 2, step, pose, 3.3 * step + 0.1,
                                     0.7 * step, stamp, 'map')))
    assert all(msg.points.width > 0 for _, msg in sent)  # the test sees something
    camera_steps.write(tmp_path, 2, len(sent), [pending_view(msg, pose) for pose, msg in sent])
    _, pending = camera_steps.read_record(tmp_path, 2)
    for (_, msg), v in zip(sent, pending):
        again = rebuild_view(_camera(piazza), piazza.points, 2, v)
        assert again is not None
        for name in ('header', 'robot_id', 'step', 'camera_pose', 'distance_m',
                     'turning_rad', 'points', 'signature'):
            assert getattr(again, name) == getattr(msg, name), name
        assert bytes(again.points.data) == bytes(msg.points.data)
        assert again == msg


def test_a_view_whose_points_changed_since_it_was_sent_is_not_rebuilt(piazza):
    """A camera restarted with another field of view would send other points under the step:
    it does not (the record's count and CRC-32 of the cloud tell)."""
    pytest.importorskip('rclpy')
    from builtin_interfaces.msg import Time

    from viscover_ros.ros.camera_views import pending_view, rebuild_view, take_view
    from viscover_ros.sim.episode import start_poses

    pose = tuple(start_poses(piazza, 1, 10.0, 0)[0])
    msg = take_view(_camera(piazza), piazza.points, 0, 4, pose, 1.0, 0.5, Time(sec=5), 'map')
    v = pending_view(msg, pose)
    assert rebuild_view(_camera(piazza), piazza.points, 0, v) == msg
    narrow = _camera(piazza, fov_deg=10.0)
    assert rebuild_view(narrow, piazza.points, 0, v) is None
