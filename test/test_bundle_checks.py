"""Scene bundles that contradict themselves are refused on load, in one line naming the file and
the field (they were once accepted and gave silently different results)."""

import shutil

import numpy as np
import pytest
import yaml

from helpers import REPO, run_cli
from viscover_ros.scene.model import Scene
from viscover_ros.util.errors import SceneFormatError

PIAZZA = REPO / 'maps' / 'piazza'


def _edit(name, **changes):
    def edit(doc):
        for key, value in changes.items():
            doc[key] = value
    return edit


def _at(key, index, value):
    def edit(doc):
        doc[key][index] = value
    return edit


SCENE_CASES = {
    # name: (edit of scene.yaml, file named, words of the message)
    'dims_z_22_to_2': (_at('dims', 2, 2), 'points.npy', ['outside the voxel grid', 'dims']),
    'origin_moved_1e6': (_at('origin', 0, -50.0 + 1e6), 'points.npy',
                         ['outside the voxel grid', 'origin']),
    'dims_88_7': (_at('dims', 0, 88.7), 'scene.yaml', ['dims[0]', 'integer', '88.7']),
    'dims_negative': (_at('dims', 1, -78), 'scene.yaml', ['dims[1]', 'integer >= 1']),
    'dims_bool': (_at('dims', 1, True), 'scene.yaml', ['dims[1]', 'True']),
    'dims_two': (_edit('dims', dims=[100, 78]), 'scene.yaml', ['dims', '3 integers']),
    'dims_too_many_voxels': (_edit('dims', dims=[10**6, 10**6, 10**6]), 'scene.yaml',
                             ['dims', 'more than']),
    'dims_wider_than_map': (_at('dims', 0, 101), 'map.pgm', ['100 x 78', '101 x 78']),
    'voxel_size_zero': (_edit('v', voxel_size=0.0), 'scene.yaml', ['voxel_size', 'positive']),
    'voxel_size_nan': (_edit('v', voxel_size=float('nan')), 'scene.yaml', ['voxel_size']),
    'voxel_size_string': (_edit('v', voxel_size='1m'), 'scene.yaml', ['voxel_size', "'1m'"]),
    'voxel_size_bigger': (_edit('v', voxel_size=2.0), 'map.yaml', ['resolution', 'voxel_size']),
    'origin_inf': (_at('origin', 1, float('inf')), 'scene.yaml', ['origin[1]', 'finite']),
    'origin_short': (_edit('o', origin=[0.0, 0.0]), 'scene.yaml', ['origin', '3 numbers']),
    'metres_per_unit_negative': (_edit('m', metres_per_unit=-1.0), 'scene.yaml',
                                 ['metres_per_unit', 'positive']),
    'points_count': (_edit('p', points=77175), 'scene.yaml', ['points: 77175', '77176']),
    'cameras_count': (_edit('c', cameras=41), 'scene.yaml', ['cameras: 41', '40 cameras']),
    'not_a_mapping': (lambda doc: doc.clear() or doc.update({'x': 1}), 'scene.yaml',
                      ['missing key']),
}


def _copy(tmp_path):
    folder = tmp_path / 'scene'
    shutil.copytree(PIAZZA, folder)
    return folder


def _rewrite(path, edit):
    doc = yaml.safe_load(path.read_text())
    edit(doc)
    path.write_text(yaml.safe_dump(doc))


def _refused(folder, file, words):
    with pytest.raises(SceneFormatError) as info:
        Scene.load(folder)
    text = str(info.value)
    assert '\n' not in text
    assert text.startswith(str(folder / file)), text
    for w in words:
        assert w in text, (w, text)
    return text


@pytest.mark.parametrize('case', sorted(SCENE_CASES))
def test_a_contradictory_scene_yaml_is_refused(tmp_path, case):
    edit, file, words = SCENE_CASES[case]
    folder = _copy(tmp_path)
    _rewrite(folder / 'scene.yaml', edit)
    _refused(folder, file, words)


@pytest.mark.parametrize('edit, words', [
    (_edit('r', resolution=0.5), ['resolution', 'voxel_size']),
    (_at('origin', 0, -49.0), ['origin', 'starts at']),
    (_edit('i', image='../map.pgm'), ['image', 'file beside it']),
    (_edit('i', image='/dev/zero'), ['image']),
    (_edit('m', mode='scale'), ['mode']),
    (_edit('t', free_thresh=0.9), ['free_thresh']),
    (_edit('n', negate=2), ['negate']),
])
def test_a_contradictory_map_yaml_is_refused(tmp_path, edit, words):
    folder = _copy(tmp_path)
    _rewrite(folder / 'map.yaml', edit)
    _refused(folder, 'map.yaml', words)


@pytest.mark.parametrize('points, words', [
    (np.zeros((0, 3)), ['no points']),
    ('far', ['row 77176', 'outside the voxel grid']),
    ('nan', ['non-finite']),
])
def test_bad_points_are_refused(tmp_path, points, words):
    folder = _copy(tmp_path)
    base = np.load(PIAZZA / 'points.npy')
    if isinstance(points, str):
        extra = [[1e300, 0.0, 0.0]] if points == 'far' else [[np.nan, 0.0, 0.0]]
        points = np.vstack([base, extra])
        _rewrite(folder / 'scene.yaml', _edit('p', points=len(points)))
    np.save(folder / 'points.npy', points)
    _refused(folder, 'points.npy', words)


def test_a_camera_that_is_not_a_camera_is_refused(tmp_path):
    folder = _copy(tmp_path)
    cams = np.load(PIAZZA / 'cameras.npy')
    cams[3, 3:6] *= 2.0  # an image-up axis of length 2
    np.save(folder / 'cameras.npy', cams)
    _refused(folder, 'cameras.npy', ['row 3', 'image-up axis'])


def test_the_commands_say_it_in_one_line(tmp_path):
    """Through `scene info` and `run` (the issue's `mean_coverage` null and 0 m runs)."""
    folder = _copy(tmp_path)
    _rewrite(folder / 'scene.yaml', _at('dims', 2, 2))
    for argv in (['scene', 'info', folder], ['run', '--scene', folder, '--out', tmp_path / 'r']):
        rc, out, err = run_cli(argv)
        assert rc == 2 and len(err.splitlines()) == 1, err
        assert f'{folder / "points.npy"}: row' in err
    assert not (tmp_path / 'r').exists()


def test_the_committed_bundle_and_a_fresh_save_pass_the_checks(tmp_path, piazza):
    piazza.save(tmp_path / 'again')
    back = Scene.load(tmp_path / 'again')
    assert np.array_equal(back.points, piazza.points) and back.grid == piazza.grid
