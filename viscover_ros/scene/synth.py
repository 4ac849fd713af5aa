"""The embedded default scene: a synthetic city square, deterministic for a seed.

An open square (about 70 m x 50 m) closed by rows of building facades of varied height, with
streets leaving it between buildings; an arcade of columns and arches along one side; a
monument (pedestal, column, statue) in the middle; a low fountain basin; bollards and lamp
posts. Facade points are dense where SfM finds features (window frames, cornices, string
courses, arches) and sparse on plain wall; the pavement gets a thin scatter; every point carries
a little noise and a few are stray outliers, as a photo reconstruction would.
"""

import math

import numpy as np

from viscover_ros.scene.reconstruction import Cameras

HALF_X = 35.0  # half width of the open square [m]
HALF_Y = 25.0  # half depth [m]
NOISE = 0.04  # Gaussian noise on every point [m]
OUTLIER_FRACTION = 0.005  # stray points, for the outlier removal to find


def _rect(rng, origin, u, v, width, height, n):
    """Return n points uniformly on the rectangle origin + a u + b v, a in [0, w], b in [0, h]."""
    a = rng.uniform(0, width, n)
    b = rng.uniform(0, height, n)
    return origin + a[:, None] * u + b[:, None] * v


def _segment(rng, p, q, n):
    t = rng.uniform(0, 1, n)[:, None]
    return p + t * (q - p)


def _plinth(rng, origin, u, length, density):
    """Return points along a wall's base (0.4 m to 1.8 m): doors, plinths, shutters, railings."""
    t = rng.uniform(0, length, int(0.6 * density * length))
    z = rng.uniform(0.4, 1.8, len(t))
    return origin + t[:, None] * u + z[:, None] * np.array([0.0, 0.0, 1.0])


def _facade(rng, origin, u, width, height, density):
    """Return the points of one facade: origin (3,) its lower left corner, u (3,) along it.

    The facade faces the square (its normal is +90 deg from u in the plane). Window frames,
    cornice and string courses are dense; the wall between is sparse.
    """
    up = np.array([0.0, 0.0, 1.0])
    pts = [_rect(rng, origin, u, up, width, height, int(0.15 * density * width * height)),
           _plinth(rng, origin, u, width, density)]
    floor = rng.uniform(3.2, 3.8)
    bay = rng.uniform(3.0, 4.5)
    win_w, win_h = 0.45 * bay, 0.5 * floor
    n_floors = max(1, int((height - 1.0) // floor))
    n_bays = max(1, int(width // bay))
    margin = (width - n_bays * bay) / 2
    per_edge = max(2, int(density * 0.9))
    for f in range(1, n_floors):  # the ground floor is shops: wide openings, fewer features
        z0 = f * floor + 0.3 * floor
        for b in range(n_bays):
            x0 = margin + b * bay + (bay - win_w) / 2
            c = [origin + (x0) * u + z0 * up, origin + (x0 + win_w) * u + z0 * up,
                 origin + (x0 + win_w) * u + (z0 + win_h) * up,
                 origin + x0 * u + (z0 + win_h) * up]
            for k in range(4):
                pts.append(_segment(rng, c[k], c[(k + 1) % 4], per_edge))
        pts.append(_segment(rng, origin + f * floor * up, origin + width * u + f * floor * up,
                            int(density * width * 0.6)))
    for b in range(n_bays):  # shop fronts
        x0 = margin + b * bay + 0.15 * bay
        pts.append(_segment(rng, origin + x0 * u + 2.6 * up,
                            origin + (x0 + 0.7 * bay) * u + 2.6 * up, per_edge))
    cornice = origin + height * up
    pts.append(_segment(rng, cornice, cornice + width * u, int(density * width * 1.5)))
    pts.append(_segment(rng, cornice - 0.5 * up, cornice - 0.5 * up + width * u,
                        int(density * width)))
    for end in (0.0, width):  # building corners are strong features
        pts.append(_segment(rng, origin + end * u, origin + end * u + height * up,
                            int(density * height)))
    return np.vstack(pts)


def _cylinder(rng, centre, radius, z0, z1, n):
    a = rng.uniform(0, 2 * math.pi, n)
    z = rng.uniform(z0, z1, n)
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), z])


def _box(rng, lo, hi, n):
    """Return n points on the four vertical faces and the top of the box lo..hi (3,)."""
    pts = []
    size = np.asarray(hi) - np.asarray(lo)
    areas = np.array([size[0] * size[2]] * 2 + [size[1] * size[2]] * 2 + [size[0] * size[1]])
    counts = rng.multinomial(n, areas / areas.sum())
    for face, m in enumerate(counts):
        p = rng.uniform(lo, hi, (m, 3))
        if face < 2:
            p[:, 1] = lo[1] if face == 0 else hi[1]
        elif face < 4:
            p[:, 0] = lo[0] if face == 2 else hi[0]
        else:
            p[:, 2] = hi[2]
        pts.append(p)
    return np.vstack(pts)


def _side(rng, start, direction, length, density, depth_dir):
    """Return the buildings along one side of the square, with street gaps between some.

    Each building is its facade onto the square plus plain flanks and a back wall (points at
    plain-wall density), so that its footprint is closed on the occupancy grid.
    """
    pts, x = [], 0.0
    up = np.array([0.0, 0.0, 1.0])
    while x < length - 4.0:
        width = min(rng.uniform(10.0, 22.0), length - x)
        height = rng.uniform(11.0, 20.0)
        depth = rng.uniform(8.0, 14.0)
        origin = start + x * direction
        plain = 0.15 * density
        pts.append(_facade(rng, origin, direction, width, height, density))
        for end in (origin, origin + width * direction):
            pts.append(_rect(rng, end, depth_dir, up, depth, height, int(plain * depth * height)))
            pts.append(_plinth(rng, end, depth_dir, depth, density))
        back = origin + depth * depth_dir
        pts.append(_rect(rng, back, direction, up, width, height, int(plain * width * height)))
        pts.append(_plinth(rng, back, direction, width, density))
        x += width
        x += rng.uniform(5.0, 8.0) if rng.uniform() < 0.35 else 0.0
    return pts


def synth_piazza(seed=0, density=18.0):
    """Return (points (N, 3) float64 [m], Cameras) of a synthetic city square for ``seed``.

    density: features per metre along strong edges (points scale with it). The map frame is the
    square's: z up, ground at z = 0, origin at the monument.
    """
    rng = np.random.default_rng(seed)
    pts = []
    ex, ey, ez = np.eye(3)
    # four sides, each facing the square; facades run counter-clockwise
    pts += _side(rng, np.array([-HALF_X, -HALF_Y, 0]), ex, 2 * HALF_X, density, -ey)
    pts += _side(rng, np.array([HALF_X, -HALF_Y, 0]), ey, 2 * HALF_Y, density, ex)
    pts += _side(rng, np.array([HALF_X, HALF_Y, 0]), -ex, 2 * HALF_X, density, ey)
    pts += _side(rng, np.array([-HALF_X, HALF_Y, 0]), -ey, 2 * HALF_Y, density, -ex)
    # an arcade along the north side: columns 4 m apart, 3.5 m in front, arches between them
    y_arc = HALF_Y - 3.5
    xs = np.arange(-HALF_X + 6.0, HALF_X - 5.0, 4.0)
    for x in xs:
        pts.append(_cylinder(rng, (x, y_arc), 0.35, 0.0, 4.5, int(density * 4)))
    for x0, x1 in zip(xs[:-1], xs[1:]):
        a = rng.uniform(0, math.pi, int(density * 4))
        r = (x1 - x0) / 2
        pts.append(np.column_stack([(x0 + x1) / 2 + r * np.cos(a), np.full(len(a), y_arc),
                                    4.5 + r * np.sin(a)]))
    pts.append(_rect(rng, np.array([xs[0], y_arc, 6.6]), ex, ez, xs[-1] - xs[0], 0.6,
                     int(density * len(xs) * 3)))
    # the monument: pedestal, column, statue
    pts.append(_box(rng, np.array([-2.5, -2.5, 0.0]), np.array([2.5, 2.5, 2.5]),
                    int(density * 40)))
    pts.append(_cylinder(rng, (0.0, 0.0), 0.9, 2.5, 16.0, int(density * 50)))
    blob = rng.normal(0, 1, (int(density * 12), 3))
    blob = blob / np.linalg.norm(blob, axis=1, keepdims=True) * [0.9, 0.9, 1.4]
    pts.append(blob + [0.0, 0.0, 17.3])
    # a fountain basin to the south-west of the monument, bollards, lamp posts
    pts.append(_cylinder(rng, (-16.0, -10.0), 4.0, 0.0, 0.8, int(density * 25)))
    pts.append(_cylinder(rng, (-16.0, -10.0), 0.4, 0.8, 2.5, int(density * 3)))
    for x in np.arange(-HALF_X + 5.0, HALF_X - 4.0, 8.0):
        pts.append(_cylinder(rng, (x, -HALF_Y + 2.0), 0.15, 0.0, 0.9, int(density * 0.8)))
        pts.append(_cylinder(rng, (x + 4.0, -HALF_Y + 5.0), 0.1, 0.0, 4.0, int(density * 1.2)))
    # the pavement: paving joints and stains give SfM a scatter of ground features (about a tenth
    # of the points, enough for the ground estimate of a reconstruction to find the pavement)
    area = 4 * HALF_X * HALF_Y
    ground = rng.uniform([-HALF_X, -HALF_Y, 0.0], [HALF_X, HALF_Y, 0.0],
                         (int(0.7 * density * area / 10), 3))
    pts.append(ground)
    points = np.vstack(pts)
    points = points + rng.normal(0.0, NOISE, points.shape)
    n_out = int(OUTLIER_FRACTION * len(points))
    stray = rng.uniform([-2 * HALF_X, -2 * HALF_Y, -5.0], [2 * HALF_X, 2 * HALF_Y, 40.0],
                        (n_out, 3))
    points = np.vstack([points, stray])
    return points, _cameras(rng)


def _cameras(rng, n=40):
    """Return cameras at eye height on a ring inside the square, looking out at the facades."""
    a = np.sort(rng.uniform(0, 2 * math.pi, n))
    centres = np.column_stack([0.6 * HALF_X * np.cos(a), 0.6 * HALF_Y * np.sin(a),
                               rng.normal(1.5, 0.05, n)])
    look = a + rng.normal(0, 0.3, n)
    pitch = rng.uniform(0.0, 0.25, n)
    forward = np.column_stack([np.cos(look) * np.cos(pitch), np.sin(look) * np.cos(pitch),
                               np.sin(pitch)])
    up = np.column_stack([-np.cos(look) * np.sin(pitch), -np.sin(look) * np.sin(pitch),
                          np.cos(pitch)])
    return Cameras(centres, up, forward)
