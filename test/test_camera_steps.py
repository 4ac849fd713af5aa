"""A camera's record of each robot's next view step (runs/camera_steps.py), the camera_robots
list it serves (core.params.parse_robot_ids) and where a robot's own camera finds the team's
topics (camera_sim.team_namespace): a restarted camera goes on from the recorded step, and a
file viscover did not write is never replaced."""

import json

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
