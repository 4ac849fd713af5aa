"""Each robot's trajectory for the page, as polylines with, per vertex, the step by which it
was driven: from trajectory.csv (headless runs), from the bag's ground truth (ROS runs
recorded with --record), or straight lines between the views (neither).

``fusion_step`` maps (robot, observation step) to the page's step at which that observation
is fused; every function returns {robot: (xy (T, 2) float64 [m], step (T,) int64)}.
"""

import csv
import math
from pathlib import Path

import numpy as np

from viscover_ros.view.inputs import ViewError

MAX_TRAJECTORY_GAP = 0.05  # [m] ground-truth samples closer than this to the last kept are dropped
MAX_TURN_GAP = 0.1  # [rad] ... unless the robot turned more than this


def trajectories_from_csv(path, fusion_step):
    """Return {robot: (xy (T, 2) float64, step (T,) int64)} from trajectory.csv.

    A row (robot, step s) lies on the way to the robot's observation s, so it is shown once that
    observation is fused: fusion_step[(robot, s)] (the last step when s was never observed).
    Raises ViewError naming the line of a row it cannot read.
    """
    out = {}
    last = max(fusion_step.values(), default=0)
    with open(path, newline='') as f:
        for line, row in enumerate(csv.DictReader(f), start=2):
            try:
                r, s = int(row['robot']), int(row['step'])
                x, y = float(row['x']), float(row['y'])
                if not (math.isfinite(x) and math.isfinite(y)):
                    raise ValueError('not finite')
            except (KeyError, TypeError, ValueError):
                raise ViewError(f'{path}, line {line}: expected robot,step,t_s,x,y,... '
                                f'(integers, then finite numbers)') from None
            out.setdefault(r, []).append((x, y, fusion_step.get((r, s), last)))
    return {r: (np.array([v[:2] for v in rows]), np.array([v[2] for v in rows], dtype=np.int64))
            for r, rows in out.items()}


def trajectories_from_bag(bag, robots, fusion_step):
    """Return {robot: (xy (T, 2), step (T,))} from a bag's /robot_<i>/ground_truth.

    A sample at time t is shown with the robot's first observation stamped at or after t (the
    bag's /observations give the stamps). Samples closer than MAX_TRAJECTORY_GAP (and turned
    less than MAX_TURN_GAP) to the last kept one are dropped. Raises ViewError if unreadable.
    """
    from rosbags.highlevel import AnyReader

    try:
        from viscover_ros.ros.convert import MessageError, planar_pose
        from viscover_ros.runs.typestore import typestore
        store = typestore()
    except Exception as exc:
        raise ViewError(f'cannot read the bag ({exc})') from None
    samples = {r: [] for r in range(robots)}
    stamps = {r: [] for r in range(robots)}
    try:
        with AnyReader([Path(bag)], default_typestore=store) as reader:
            want = {f'/robot_{r}/ground_truth': r for r in range(robots)}
            conns = [c for c in reader.connections
                     if c.topic in want or c.topic == '/observations']
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                if conn.topic == '/observations':
                    if msg.robot_id < robots:
                        stamps[msg.robot_id].append((stamp, msg.step))
                    continue
                try:
                    samples[want[conn.topic]].append((stamp, *planar_pose(msg.pose.pose)))
                except MessageError:
                    continue  # a bad sample is not drawn; the others are
    except Exception as exc:
        raise ViewError(f'{bag}: cannot read ({exc})') from None
    last = max(fusion_step.values(), default=0)
    out = {}
    for r in range(robots):
        rows = sorted(samples[r])
        if not rows:
            continue
        obs = sorted(stamps[r])
        obs_t = np.array([t for t, _ in obs], dtype=np.int64)
        obs_k = np.array([fusion_step.get((r, s), last) for _, s in obs] + [last],
                         dtype=np.int64)
        kept = [rows[0]]
        for row in rows[1:]:
            d = math.hypot(row[1] - kept[-1][1], row[2] - kept[-1][2])
            turn = abs(math.remainder(row[3] - kept[-1][3], 2 * math.pi))
            if d > MAX_TRAJECTORY_GAP or turn > MAX_TURN_GAP:
                kept.append(row)
        if kept[-1] is not rows[-1]:
            kept.append(rows[-1])
        t = np.array([k[0] for k in kept], dtype=np.int64)
        step = obs_k[np.searchsorted(obs_t, t, side='left')]
        out[r] = (np.array([k[1:3] for k in kept]), np.maximum.accumulate(step))
    return out


def trajectories_from_views(obs, fusion_step):
    """Return {robot: (xy (T, 2), step (T,))}: straight lines between the robot's views."""
    out = {}
    for k, row in enumerate(obs, start=1):
        out.setdefault(int(row[0]), []).append((row[2], row[3], k))
    return {r: (np.array([v[:2] for v in rows]), np.array([v[2] for v in rows], dtype=np.int64))
            for r, rows in out.items()}
