"""Alignment of an SfM reconstruction (arbitrary frame and scale) to the metric, z-up map frame.

SPEC.md, Scenes: up from the cameras' image-up axes, ground from a low percentile of the points
under the cameras, scale from the camera height (or given), x/y centred on the cameras.
One refinement departs from SPEC.md's plain mean (docs/design.md, "Departures from SPEC.md"):
cameras whose image-up disagrees with the consensus (a portrait photo) are left out of the mean.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from viscover_ros.util.errors import SceneError

UP_OUTLIER_DEG = 45.0  # cameras whose image-up is this far from the consensus are left out
MIN_FOOTPRINT_POINTS = 20  # fewer points under the cameras than this: use every point


@dataclass
class Alignment:
    """The similarity x_map = scale * rotation @ x + translation, and how it was found.

    rotation: (3, 3); scale: metres per input unit; translation: (3,) [m];
    up: (3,) unit up axis in the input frame; camera_inliers: (C,) bool, the cameras that
    agreed on up (None without cameras).
    """

    rotation: np.ndarray
    scale: float
    translation: np.ndarray
    up: np.ndarray
    camera_inliers: np.ndarray | None = None

    def apply(self, points):
        """Return points (N, 3) in the map frame [m]."""
        return self.scale * np.asarray(points, dtype=np.float64) @ self.rotation.T \
            + self.translation

    def matrix(self):
        """Return the 4 x 4 similarity matrix."""
        m = np.eye(4)
        m[:3, :3] = self.scale * self.rotation
        m[:3, 3] = self.translation
        return m


def estimate_up(cam_up, max_angle_deg=UP_OUTLIER_DEG):
    """Return the unit up axis (3,) and the inlier mask (C,) from cameras' image-up axes (C, 3).

    SPEC's normalised mean, made robust: cameras more than ``max_angle_deg`` from the mean (a
    portrait photo, a camera held sideways) are dropped and the mean is taken again, until the
    set no longer changes. Every camera is kept when they all disagree.
    """
    u = np.asarray(cam_up, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    inliers = np.ones(len(u), dtype=bool)
    cos_max = np.cos(np.radians(max_angle_deg))
    for _ in range(10):
        mean = u[inliers].mean(axis=0)
        norm = np.linalg.norm(mean)
        if norm < 1e-9:
            raise SceneError('the cameras disagree on which way is up (their image-up axes '
                             'cancel out); give --up')
        up = mean / norm
        new = (u @ up) >= cos_max
        if not new.any() or np.array_equal(new, inliers):
            break
        inliers = new
    return up, inliers


def rotation_to_z(up):
    """Return the smallest rotation (3, 3) that maps the unit vector ``up`` to +z."""
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(up, z)
    c = float(up @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))


def align(points, cameras, camera_height, metres_per_unit=None, up=None, ground_percentile=5.0):
    """Find the map-frame alignment of a reconstruction.

    points: (N, 3) input frame; cameras: reconstruction.Cameras or None; camera_height [m];
    metres_per_unit: scale when known (else from the camera height); up: (3,) input-frame up
    when known (else from the cameras; +z without cameras). Returns an Alignment.
    """
    points = np.asarray(points, dtype=np.float64)
    inliers = None
    if up is None:
        if cameras is None or len(cameras) == 0:
            up = np.array([0.0, 0.0, 1.0])
        else:
            up, inliers = estimate_up(cameras.up)
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    rot = rotation_to_z(up)
    p = points @ rot.T
    if cameras is not None and len(cameras):
        cams = cameras.centres @ rot.T
        use = cams if inliers is None else cams[inliers]
        ground = _ground_under(p, use, ground_percentile)
        stand = float(np.median(use[:, 2])) - ground
        if metres_per_unit is None:
            if not stand > 0:
                raise SceneError(
                    f'the cameras stand at or below the ground ({stand:.4g} units above it); '
                    f'give --metres-per-unit and --up')
            metres_per_unit = camera_height / stand
        centre_xy = use[:, :2].mean(axis=0)
    else:
        ground = float(np.percentile(p[:, 2], ground_percentile))
        metres_per_unit = 1.0 if metres_per_unit is None else metres_per_unit
        centre_xy = np.median(p[:, :2], axis=0)
    if not (metres_per_unit > 0 and np.isfinite(metres_per_unit)):
        raise SceneError(f'metres per unit must be positive, got {metres_per_unit}')
    s = float(metres_per_unit)
    translation = -s * np.array([centre_xy[0], centre_xy[1], ground])
    return Alignment(rot, s, translation, up, inliers)


def canonical_xy(xy, reference):
    """Return planar points xy (N, 2) in the principal axes of ``reference`` (K, 2).

    Extents measured along those axes do not depend on the heading of the reconstruction's
    arbitrary frame (the per-axis extents of the raw frame would).
    """
    reference = np.asarray(reference, dtype=np.float64)
    if len(reference) < 2:
        return np.asarray(xy, dtype=np.float64)
    _, vecs = np.linalg.eigh(np.cov(reference.T))
    return (np.asarray(xy, dtype=np.float64) - reference.mean(axis=0)) @ vecs


def _ground_under(p, cams, percentile):
    """Return the ground height: a low percentile of the point heights under the cameras.

    "Under the cameras" is within half the cameras' horizontal extent of any camera (at least a
    tenth of the points' extent), so a handful of cameras in one corner still finds its ground.
    Extents are taken along the cameras' principal axes, so that the result does not depend on
    the heading of the reconstruction's frame.
    """
    cxy = canonical_xy(cams[:, :2], cams[:, :2])
    pxy = canonical_xy(p[:, :2], cams[:, :2])
    span = np.ptp(cxy, axis=0).max() if len(cams) > 1 else 0.0
    radius = max(0.5 * span, 0.1 * np.ptp(pxy, axis=0).max())
    dist, _ = cKDTree(cams[:, :2]).query(p[:, :2])
    under = p[dist <= radius, 2]
    if len(under) < MIN_FOOTPRINT_POINTS:
        under = p[:, 2]
    return float(np.percentile(under, percentile))
