"""The scene: feature points in the map frame, their voxel grid, the occupancy grid, the cameras.

``build_scene`` turns a Reconstruction into a Scene (align, crop, remove outliers, voxelise,
derive the occupancy grid); ``Scene.load`` / ``Scene.save`` read and write the scene bundle.
"""

from dataclasses import dataclass, field

import numpy as np

from viscover_ros.core.grid import build_occupancy, FREE, OCCUPIED, VoxelGrid
from viscover_ros.scene.align import align
from viscover_ros.scene.bundle import read_bundle_parts, write_bundle
from viscover_ros.util.errors import SceneError


@dataclass
class Scene:
    """A scene bundle in memory.

    points: (N, 3) float64 [m, map frame]; grid: VoxelGrid; occupancy: OccupancyGrid;
    cameras: reconstruction.Cameras in the map frame, or None; meta: the scene.yaml fields.
    """

    points: np.ndarray
    grid: VoxelGrid
    occupancy: object
    cameras: object = None
    meta: dict = field(default_factory=dict)

    @property
    def metres_per_unit(self):
        """Return the scale of the source reconstruction [m per unit]."""
        return float(self.meta.get('metres_per_unit', 1.0))

    @property
    def source(self):
        """Return where the scene came from."""
        return str(self.meta.get('source', ''))

    @classmethod
    def load(cls, folder):
        """Read a scene bundle folder (raises SceneFormatError with a one-line reason)."""
        points, grid, occ, meta, cameras = read_bundle_parts(folder)
        return cls(points, grid, occ, cameras, meta)

    def save(self, folder, force=False):
        """Write this scene as a bundle folder, atomically (replacing only a previous bundle,
        unless ``force``: see util.outputs)."""
        meta = {k: v for k, v in self.meta.items() if k not in ('voxel_size', 'origin', 'dims',
                                                                  'points', 'cameras')}
        write_bundle(folder, self.points, self.grid, self.occupancy, meta, self.cameras, force)

    def point_voxels(self):
        """Return the flat voxel id (N,) int64 of every point (all points lie in the grid)."""
        return self.grid.flat(self.grid.voxel_index(self.points))

    def info(self):
        """Return the scene's figures as a dict (points, voxels, extent, free cells, scale)."""
        # a loaded bundle has points (scene.bundle refuses one without); the extent of none is 0
        pts = self.points if len(self.points) else np.zeros((1, 3))
        lo = pts.min(axis=0)
        hi = pts.max(axis=0)
        cells = self.occupancy.cells
        occupied_voxels = len(np.unique(self.point_voxels()))
        return {
            'source': self.source,
            'points': int(len(self.points)),
            'cameras': 0 if self.cameras is None else int(len(self.cameras)),
            'voxel_size_m': self.grid.size,
            'dims': list(self.grid.dims),
            'voxels': self.grid.n_voxels,
            'voxels_with_points': int(occupied_voxels),
            'extent_m': [round(float(v), 3) for v in (hi - lo)],
            'bounds_min_m': [round(float(v), 3) for v in lo],
            'bounds_max_m': [round(float(v), 3) for v in hi],
            'free_cells': int(np.count_nonzero(cells == FREE)),
            'occupied_cells': int(np.count_nonzero(cells == OCCUPIED)),
            'unknown_cells': int(np.count_nonzero(cells < 0)),
            'metres_per_unit': self.metres_per_unit,
        }


def remove_outliers(points, neighbours, std_ratio):
    """Return the (M,) indices kept by open3d's statistical outlier removal of points (N, 3)."""
    if neighbours <= 0 or len(points) <= neighbours:
        return np.arange(len(points))
    import open3d as o3d  # heavy; loaded only when a scene is built

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = cloud.remove_statistical_outlier(nb_neighbors=int(neighbours),
                                               std_ratio=float(std_ratio))
    return np.sort(np.asarray(kept, dtype=np.int64))


def build_scene(recon, params, metres_per_unit=None, up=None):
    """Build a Scene from a Reconstruction: align it to the map frame, then ``finish_scene``.

    params: the effective parameters (see core.params; uses camera_height, voxel_size,
    obstacle_*, occupied_threshold, inflate_radius, outlier_*, crop_percentile,
    ground_percentile). Raises SceneError when the result is unusable (no free cell).
    """
    al = align(recon.points, recon.cameras, params['camera_height'], metres_per_unit, up,
               params['ground_percentile'])
    cameras = None
    if recon.cameras is not None and len(recon.cameras):
        cameras = recon.cameras.transformed(al.rotation, al.scale, al.translation)
    meta = {
        'source': recon.source,
        'metres_per_unit': float(al.scale),
        'transform': [[float(v) for v in row] for row in al.matrix()],
        'up_input': [float(v) for v in al.up],
        'cameras_agreeing_on_up': None if al.camera_inliers is None
        else int(al.camera_inliers.sum()),
    }
    return finish_scene(al.apply(recon.points), cameras, params, meta)


def finish_scene(points, cameras, params, meta):
    """Crop, remove outliers, voxelise and derive the occupancy grid of map-frame points.

    points: (N, 3) float64 [m], z up, ground at z = 0; cameras: reconstruction.Cameras (map frame)
    or None, whose positions count as known ground; meta: scene.yaml fields to keep.
    """
    n_read = len(points)
    if params['crop_percentile'] < 100:
        centre = np.zeros(2) if cameras is None else cameras.centres[:, :2].mean(axis=0)
        radial = np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1])
        points = points[radial <= np.percentile(radial, params['crop_percentile'])]
    points = points[remove_outliers(points, params['outlier_neighbors'],
                                    params['outlier_std_ratio'])]
    if len(points) == 0:
        raise SceneError(f'{meta.get("source", "scene")}: no points left after cropping and '
                         f'outlier removal')
    known = None
    grid_points = points
    if cameras is not None:
        grid_points = np.vstack([points, cameras.centres * [1.0, 1.0, 0.0]])
        known = cameras.centres[:, :2]
    try:
        grid = VoxelGrid.covering(grid_points, params['voxel_size'], params['grid_offset'])
    except SceneError as exc:  # far too large for its voxel size: say which input
        raise SceneError(f'{meta.get("source", "scene")}: {exc}') from None
    occ = build_occupancy(points, grid, params['obstacle_min_z'], params['obstacle_max_z'],
                          params['occupied_threshold'], params['inflate_radius'], known)
    if not np.any(occ.cells == FREE):
        raise SceneError(f'{meta.get("source", "scene")}: the scene leaves no free cell to drive '
                         f'on (occupied_threshold {params["occupied_threshold"]}, voxel size '
                         f'{params["voxel_size"]} m)')
    meta = {**meta, 'camera_height': float(params['camera_height']), 'points_read': int(n_read),
            'build': {k: params[k] for k in ('voxel_size', 'grid_offset', 'obstacle_min_z',
                                             'obstacle_max_z',
                                             'occupied_threshold', 'inflate_radius',
                                             'outlier_neighbors', 'outlier_std_ratio',
                                             'crop_percentile', 'ground_percentile')}}
    return Scene(points, grid, occ, cameras, meta)


def synth_scene(seed, params):
    """Return the synthetic piazza Scene for ``seed`` (core.synth), built like any other."""
    from viscover_ros.scene.synth import synth_piazza

    points, cameras = synth_piazza(seed)
    return finish_scene(points, cameras, params, {'source': f'synthetic piazza, seed {seed}',
                                                  'metres_per_unit': 1.0, 'seed': int(seed)})
