"""Top-down figures of a run, like the paper's Figs. 5 and 6.

The occupancy map, the scene points, each robot's path in its own colour, the voxels covered so
far shaded by coverage (the mean psi of each column's full voxels), and the rays of each robot's
last observation.
"""

import csv
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
from matplotlib.collections import LineCollection
import matplotlib.pyplot as plt
import numpy as np

from viscover_ros.core import params as P
from viscover_ros.core.grid import FREE, OCCUPIED
from viscover_ros.core.metrics import replay
from viscover_ros.core.visibility import Camera, PointVisibility
from viscover_ros.runs.files import read_observations
from viscover_ros.scene.model import Scene

ROBOT_COLOURS = ('tab:red', 'tab:green', 'tab:blue', 'tab:orange', 'tab:purple', 'tab:brown',
                 'tab:pink', 'tab:olive', 'tab:cyan', 'tab:gray')
MAX_RAYS = 150  # rays drawn per robot's last view


def _paths(run_dir, observations):
    """Return {robot: (K, 2) path}: trajectory.csv when present (headless), else the views."""
    traj = Path(run_dir) / 'trajectory.csv'
    paths = {}
    if traj.exists():
        with open(traj, newline='') as f:
            for row in csv.DictReader(f):
                paths.setdefault(int(row['robot']), []).append((float(row['x']),
                                                                 float(row['y'])))
    else:
        for robot, _, x, y, _, _ in observations:
            paths.setdefault(robot, []).append((x, y))
    return {r: np.array(p) for r, p in paths.items()}


def draw_run(ax, scene, params, observations, paths, title=None):
    """Draw one run on ``ax``; observations: rows (robot, step, x, y, yaw, distance_m)."""
    occ = scene.occupancy
    img = np.full(occ.cells.shape, 0.85)
    img[occ.cells == FREE] = 1.0
    img[occ.cells == OCCUPIED] = 0.35
    ox, oy = occ.origin
    nx, ny = occ.shape
    extent = (ox, ox + nx * occ.resolution, oy, oy + ny * occ.resolution)
    ax.imshow(img.T, origin='lower', extent=extent, cmap='gray', vmin=0, vmax=1,
              interpolation='nearest')
    poses = np.array([row[2:5] for row in observations], dtype=np.float64).reshape(-1, 3)
    cmap = replay(scene, params, poses)
    grid = scene.grid
    full = np.flatnonzero(cmap.n)
    if len(full):
        idx = grid.unflat(full)
        col_sum = np.zeros((nx, ny))
        col_n = np.zeros((nx, ny))
        np.add.at(col_sum, (idx[:, 0], idx[:, 1]), cmap.psi()[full])
        np.add.at(col_n, (idx[:, 0], idx[:, 1]), 1)
        seen = np.full((nx, ny), np.nan)
        seen[col_n > 0] = col_sum[col_n > 0] / col_n[col_n > 0]
        im = ax.imshow(seen.T, origin='lower', extent=extent, cmap='viridis', vmin=0, vmax=1,
                       alpha=0.75, interpolation='nearest')
        plt.colorbar(im, ax=ax, fraction=0.035, pad=0.01, label='coverage psi (column mean)')
    pts = scene.points
    step = max(1, len(pts) // 20000)
    ax.scatter(pts[::step, 0], pts[::step, 1], s=0.2, c='k', alpha=0.25, linewidths=0,
               rasterized=True)  # a vector scatter of 20k points makes a 4 MB SVG
    camera = Camera.from_params(params)
    vis = PointVisibility(scene.points, camera)
    last = {}
    for row in observations:
        last[row[0]] = row
    for robot, path in sorted(paths.items()):
        colour = ROBOT_COLOURS[robot % len(ROBOT_COLOURS)]
        ax.plot(path[:, 0], path[:, 1], '-', color=colour, lw=1.4, label=f'robot {robot}')
        ax.plot(path[0, 0], path[0, 1], 'o', color=colour, ms=5)
        if robot in last:
            _, _, x, y, yaw, _ = last[robot]
            seen_idx = vis.visible(np.array([x, y, yaw]))
            pick = seen_idx[::max(1, len(seen_idx) // MAX_RAYS)]
            rays = [((x, y), (px, py)) for px, py in pts[pick, :2]]
            ax.add_collection(LineCollection(rays, colors='k', linewidths=0.3, alpha=0.5))
            ax.arrow(x, y, 2.0 * np.cos(yaw), 2.0 * np.sin(yaw), color=colour, width=0.15,
                     length_includes_head=True)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(loc='upper right', fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return cmap


def run_figure(scene_dir, run_dir, metrics, out=None):
    """Write the top-down figure of a run folder (PNG and SVG); return the PNG path."""
    run_dir = Path(run_dir)
    obs_path = run_dir / 'observations.csv'
    if not obs_path.exists():
        return None
    observations = read_observations(obs_path)
    scene = Scene.load(scene_dir)
    params = {**P.defaults(), **{k: v for k, v in metrics['params'].items() if k in P.BY_NAME}}
    fig, ax = plt.subplots(figsize=(8, 7))
    vpm = metrics.get('voxels_per_metre')
    title = (f"{metrics['strategy']}, {metrics['robots']} robots, seed {metrics['seed']}: "
             f"{metrics['voxels_observed']} voxels over {metrics['distance_m']:.0f} m"
             + (f' ({vpm:.1f} per m)' if vpm else ''))
    draw_run(ax, scene, params, observations, _paths(run_dir, observations), title)
    fig.tight_layout()
    out = Path(out) if out else run_dir / 'trajectories.png'
    fig.savefig(out, dpi=110)
    fig.savefig(out.with_suffix('.svg'))
    plt.close(fig)
    return out
