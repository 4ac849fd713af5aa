"""Fuzzing the readers: any input gives a valid Reconstruction or a SceneFormatError.

Mutations of small valid files (truncations, byte flips, inserted garbage) and random bytes;
never any other exception, and whatever is returned is finite and well-shaped.
"""

import bz2
import os
from pathlib import Path
import subprocess
import sys
import tempfile

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from helpers import tiny_bal
from viscover_ros.core.grid import OccupancyGrid, VoxelGrid
from viscover_ros.scene.bal import read_bal
from viscover_ros.scene.bundle import write_bundle
from viscover_ros.scene.colmap import read_colmap
from viscover_ros.scene.model import Scene
from viscover_ros.scene.pointcloud import read_point_cloud
from viscover_ros.util.errors import SceneFormatError

# VISCOVER_FUZZ_EXAMPLES=5000 for a longer hunt than the default run's
FUZZ = settings(max_examples=int(os.environ.get('VISCOVER_FUZZ_EXAMPLES', '150')), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
VALID_BAL = tiny_bal(np.random.default_rng(0))[0].encode()

COLMAP_POINTS = b"""# 3D point list with one line of data per point:
#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)
1 0.5 -1.25 3.0 128 64 32 0.5 1 0 2 1
2 1.5 0.25 2.0 10 20 30 0.25 1 1
3 -2.0 4.0 1.0 255 255 255 1.0 2 0
"""
COLMAP_IMAGES = b"""# Image list with two lines of data per image:
1 1.0 0.0 0.0 0.0 0.5 0.25 -1.0 1 a.jpg
10.0 20.0 1 30.0 40.0 -1
2 0.7071 0.0 0.7071 0.0 -0.5 0.0 2.0 1 b.jpg

"""
PLY_ASCII = b"""ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
end_header
0 0 0
1 0 0
0 1 0.5
0.25 0.75 2
"""
PCD_ASCII = b"""# .PCD v0.7 - Point Cloud Data file format
VERSION 0.7
FIELDS x y z
SIZE 4 4 4
TYPE F F F
COUNT 1 1 1
WIDTH 4
HEIGHT 1
VIEWPOINT 0 0 0 1 0 0 0
POINTS 4
DATA ascii
0 0 0
1 0 0
0 1 0.5
0.25 0.75 2
"""


@st.composite
def mutated(draw, data):
    """``data`` with one of: a truncation, byte flips, inserted garbage, or random bytes."""
    kind = draw(st.sampled_from(['truncate', 'flip', 'insert', 'delete', 'random']))
    b = bytearray(data)
    if kind == 'truncate':
        return bytes(b[:draw(st.integers(0, len(b) - 1))])
    if kind == 'flip':
        for _ in range(draw(st.integers(1, 6))):
            i = draw(st.integers(0, len(b) - 1))
            b[i] = draw(st.integers(0, 255))
        return bytes(b)
    if kind == 'insert':
        i = draw(st.integers(0, len(b)))
        garbage = draw(st.one_of(st.binary(min_size=1, max_size=40),
                                 st.text('0123456789.-+eE naif\n\t', min_size=1, max_size=40)
                                 .map(str.encode)))
        return bytes(b[:i] + garbage + b[i:])
    if kind == 'delete':
        i = draw(st.integers(0, len(b) - 1))
        return bytes(b[:i] + b[i + draw(st.integers(1, 20)):])
    return draw(st.binary(max_size=400))


def _check_reconstruction(recon):
    pts = recon.points
    assert pts.ndim == 2 and pts.shape[1] == 3 and len(pts) > 0
    assert np.isfinite(pts).all()
    if recon.cameras is not None:
        for arr in (recon.cameras.centres, recon.cameras.up, recon.cameras.forward):
            assert arr.shape == (len(recon.cameras), 3)
            assert np.isfinite(arr).all()


def _write(folder, name, data):
    path = Path(folder) / name
    path.write_bytes(data)
    return path


def _one_line(exc, path):
    msg = str(exc)
    assert '\n' not in msg
    assert str(path) in msg
    return msg


def test_the_seeds_are_valid(tmp_path):
    """The unmutated inputs read (so the fuzzing starts from files that work)."""
    recon = read_bal(_write(tmp_path, 'a.txt', VALID_BAL))
    assert recon.points.shape == (6, 3) and len(recon.cameras) == 2
    _write(tmp_path, 'images.txt', COLMAP_IMAGES)
    recon = read_colmap(_write(tmp_path, 'points3D.txt', COLMAP_POINTS))
    assert recon.points.tolist() == [[0.5, -1.25, 3.0], [1.5, 0.25, 2.0], [-2.0, 4.0, 1.0]]
    assert len(recon.cameras) == 2
    assert np.allclose(recon.cameras.centres[0], [-0.5, -0.25, 1.0])  # -R^T t with R = I
    for name, data in CLOUDS.items():
        recon = read_point_cloud(_write(tmp_path, name, data))
        assert np.allclose(recon.points, [[0, 0, 0], [1, 0, 0], [0, 1, 0.5], [0.25, 0.75, 2]])


def _read_bal_or_one_line_error(data, name):
    with tempfile.TemporaryDirectory() as folder:
        path = _write(folder, name, data)
        try:
            recon = read_bal(path)
        except SceneFormatError as exc:
            _one_line(exc, path)
        else:
            _check_reconstruction(recon)


@FUZZ
@given(mutated(VALID_BAL))
def test_bal_reader_fuzz(data):
    _read_bal_or_one_line_error(data, 'problem-2-6-pre.txt')


@FUZZ
@given(mutated(bz2.compress(VALID_BAL)))
def test_bal_bz2_reader_fuzz(data):
    _read_bal_or_one_line_error(data, 'problem-2-6-pre.txt.bz2')


@FUZZ
@given(mutated(COLMAP_POINTS), mutated(COLMAP_IMAGES), st.booleans())
def test_colmap_reader_fuzz(points, images, corrupt_images):
    with tempfile.TemporaryDirectory() as folder:
        _write(folder, 'images.txt', images if corrupt_images else COLMAP_IMAGES)
        path = _write(folder, 'points3D.txt', COLMAP_POINTS if corrupt_images else points)
        try:
            recon = read_colmap(path)
        except SceneFormatError as exc:
            assert '\n' not in str(exc) and folder in str(exc)
        else:
            _check_reconstruction(recon)


_XYZ = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.5], [0.25, 0.75, 2]], dtype='<f4').tobytes()
PLY_BINARY = (b'ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n'
              b'property float y\nproperty float z\nend_header\n' + _XYZ)
PCD_BINARY = (b'VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\n'
              b'HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA binary\n' + _XYZ)
CLOUDS = {'ascii.ply': PLY_ASCII, 'binary.ply': PLY_BINARY, 'ascii.pcd': PCD_ASCII,
          'binary.pcd': PCD_BINARY}


def fuzz_point_cloud(name, folder):
    """Fuzz read_point_cloud on mutations of CLOUDS[name], each written to folder / name.

    Run in a child process by the test below: open3d parses the files in C++, and a malformed
    header once crashed it (a segfault takes the whole interpreter); the last input stays on
    disk for the report.
    """
    path = Path(folder) / name

    @FUZZ
    @given(mutated(CLOUDS[name]))
    def fuzz(data):
        path.write_bytes(data)
        try:
            recon = read_point_cloud(path)
        except SceneFormatError as exc:
            _one_line(exc, path)
        else:
            _check_reconstruction(recon)
            if name.startswith('ascii'):
                # every coordinate returned is a number written in the file (open3d once made
                # up values for malformed rows: uninitialised memory, shifted rows)
                written = set()
                for token in data.split():
                    try:
                        written.add(float(token))
                    except ValueError:
                        pass
                assert set(recon.points.ravel().tolist()) <= written, recon.points

    fuzz()


@pytest.mark.parametrize('name', sorted(CLOUDS))
def test_point_cloud_reader_fuzz(name, tmp_path):
    script = (f'import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); '
              f'import test_readers_fuzz as t; t.fuzz_point_cloud({name!r}, {str(tmp_path)!r})')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          errors='replace', timeout=300)
    last = (tmp_path / name).read_bytes() if (tmp_path / name).exists() else b''
    assert proc.returncode == 0, f'exit {proc.returncode} on {last!r}:\n{proc.stderr[-3000:]}'


def test_pcd_header_that_crashed_open3d(tmp_path):
    """Regression: a COUNT entry that is not a number made open3d read a field of 0 values and
    crash; now the header check refuses it (in a child, so that a crash fails only this)."""
    bad = PCD_ASCII.replace(b'COUNT 1 1 1', b'COUNT 1 1 \x19')
    path = _write(tmp_path, 'bad.pcd', bad)
    script = ('import sys\nfrom viscover_ros.scene.pointcloud import read_point_cloud\n'
              'from viscover_ros.util.errors import SceneFormatError\n'
              f'try:\n    read_point_cloud({str(path)!r})\n'
              'except SceneFormatError as exc:\n    print(exc)\n    sys.exit(3)\n')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 3, proc.stderr[-2000:]
    assert f'{path}: line 6: ' in proc.stdout


def test_bal_camera_that_overflows(tmp_path):
    """Finite values so large that a camera's rotation or centre overflows are refused."""
    lines = VALID_BAL.decode().split('\n')
    lines[5] = lines[6] = '1e308'  # camera 0's rotation vector (x, y) after 4 observation lines
    path = _write(tmp_path, 'big.txt', '\n'.join(lines).encode())
    with pytest.raises(SceneFormatError, match=r'big.txt: line 6: camera 0: '):
        read_bal(path)


@pytest.fixture(scope='module')
def bundle_bytes(tmp_path_factory):
    """The files of a small valid scene bundle."""
    folder = tmp_path_factory.mktemp('bundle') / 'scene'
    rng = np.random.default_rng(4)
    points = rng.uniform([0, 0, 0], [4, 3, 2], (50, 3))
    grid = VoxelGrid((0.0, 0.0, 0.0), 1.0, (4, 3, 2))
    cells = rng.choice(np.array([0, 100, -1], dtype=np.int8), (4, 3))
    occ = OccupancyGrid(cells, (0.0, 0.0), 1.0)
    write_bundle(folder, points, grid, occ, {'source': 'test', 'metres_per_unit': 1.0})
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_bundle_round_trip(bundle_bytes, tmp_path):
    for name, data in bundle_bytes.items():
        _write(tmp_path, name, data)
    scene = Scene.load(tmp_path)
    assert scene.points.shape == (50, 3)
    assert scene.grid == VoxelGrid((0.0, 0.0, 0.0), 1.0, (4, 3, 2))
    assert set(np.unique(scene.occupancy.cells)) <= {-1, 0, 100}


@FUZZ
@given(st.data())
def test_bundle_loader_fuzz(bundle_bytes, data):
    name = data.draw(st.sampled_from(sorted(bundle_bytes)))
    corrupt = data.draw(mutated(bundle_bytes[name]))
    with tempfile.TemporaryDirectory() as folder:
        for other, content in bundle_bytes.items():
            _write(folder, other, corrupt if other == name else content)
        try:
            scene = Scene.load(folder)
        except SceneFormatError as exc:
            assert '\n' not in str(exc) and folder in str(exc)
        else:
            assert scene.points.ndim == 2 and scene.points.shape[1] == 3
            assert np.isfinite(scene.points).all()
            assert scene.occupancy.cells.shape == scene.grid.dims[:2]
            assert set(np.unique(scene.occupancy.cells)) <= {-1, 0, 100}


@pytest.mark.parametrize('name, options', [
    ('a.pcd', {'write_ascii': True}), ('b.pcd', {}), ('c.pcd', {'compressed': True}),
    ('a.ply', {'write_ascii': True}), ('b.ply', {}),
])
def test_point_clouds_written_by_open3d_read_back(name, options, tmp_path, rng):
    """The header checks refuse nothing open3d itself writes (colours and normals included)."""
    import open3d as o3d

    xyz = rng.uniform(-50, 50, (300, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    cloud.colors = o3d.utility.Vector3dVector(rng.random((300, 3)))
    cloud.normals = o3d.utility.Vector3dVector(rng.normal(size=(300, 3)))
    path = tmp_path / name
    assert o3d.io.write_point_cloud(str(path), cloud, **options)
    recon = read_point_cloud(path)
    assert recon.cameras is None
    assert np.allclose(recon.points, xyz, atol=1e-4)


TEXT_INPUTS = {'a.txt': VALID_BAL, 'points3D.txt': COLMAP_POINTS, 'ascii.ply': PLY_ASCII,
               'ascii.pcd': PCD_ASCII}


@pytest.mark.parametrize('name', sorted(TEXT_INPUTS))
@pytest.mark.parametrize('byte', [0x01, 0x08, 0x0e, 0x1c, 0x1f, 0x7f])
def test_a_control_byte_in_a_text_format_is_refused_not_read_as_space(tmp_path, name, byte):
    """Python's str.split and float() take 0x1c-0x1f for whitespace: '\\x1c.25' read as 0.25
    (the fuzzer found it) where the formats' own tools refuse the token. Every text reader
    refuses any such byte with one line naming the file and the byte's offset."""
    data = TEXT_INPUTS[name]
    at = data.rindex(b'0.25') if b'0.25' in data else data.rindex(b' ') + 1
    bad = data[:at] + bytes([byte]) + data[at:]
    if name == 'points3D.txt':
        _write(tmp_path, 'images.txt', COLMAP_IMAGES)
    reader = {'a.txt': read_bal, 'points3D.txt': read_colmap}.get(name, read_point_cloud)
    path = _write(tmp_path, name, bad)
    with pytest.raises(SceneFormatError) as err:
        reader(path)
    msg = _one_line(err.value, path)
    assert f'offset {at}' in msg and f'0x{byte:02x}' in msg, msg
