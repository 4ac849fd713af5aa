"""Read a reconstruction in any supported format, the reader chosen by the file's suffix.

Every reader raises SceneFormatError with one line that names the file, the line or byte offset
where it applies, and what is wrong: scene.bal (BAL problems), scene.colmap (COLMAP text models)
and scene.pointcloud (PLY and PCD), all reading their bytes through scene.bounded.
"""

from pathlib import Path

from viscover_ros.scene.bal import read_bal
from viscover_ros.scene.colmap import read_colmap
from viscover_ros.scene.pointcloud import read_point_cloud
from viscover_ros.util.errors import SceneFormatError

READERS = {'.txt': 'bal_or_colmap', '.bz2': 'bal', '.ply': 'cloud', '.pcd': 'cloud'}


def read_reconstruction(path):
    """Read any supported input, chosen by its extension; raise SceneFormatError otherwise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.bz2' and path.stem.lower().endswith('.txt'):
        return read_bal(path)
    if suffix == '.txt':
        if path.name == 'points3D.txt':
            return read_colmap(path)
        return read_bal(path)
    if suffix in ('.ply', '.pcd'):
        return read_point_cloud(path)
    raise SceneFormatError(
        f'{path}: unknown extension {path.suffix!r} (expected .txt or .txt.bz2 for BAL, '
        f'points3D.txt for COLMAP, .ply or .pcd)')
