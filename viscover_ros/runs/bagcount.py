"""What a run's bag holds against what its controller has: the observations and the goals.

A recorder that stalls (a slow disk, a SIGSTOP) records KEEP_ALL, but what the publishers'
KEEP_LAST histories overwrote meanwhile is gone (the camera keeps observation_history views,
for the whole team). ``bag_gap`` counts the distinct (robot, step) observations of
/observations and the goals of each robot (the distinct goal_seq of its nav_status, which the
simulator repeats every second) and compares them with the controller's observations.csv and
decisions.csv: the launcher writes the result into metrics.json (bag_gap) and says when
something is missing.
"""

import csv
from pathlib import Path
import re

_NAV = re.compile(r'^/robot_(\d+)/nav_status$')
MAX_LISTED = 20  # missing (robot, step) pairs listed in metrics.json


def bag_contents(bag):
    """Return ({(robot, step)} of /observations, {robot: {goal_seq > 0}} of nav_status) of a
    bag folder that reads (rosbags)."""
    from rosbags.highlevel import AnyReader

    from viscover_ros.runs.typestore import typestore

    observations, goals = set(), {}
    with AnyReader([Path(bag)], default_typestore=typestore()) as reader:
        wanted = [c for c in reader.connections
                  if c.topic == '/observations' or _NAV.match(c.topic)]
        for conn, _, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/observations':
                observations.add((int(msg.robot_id), int(msg.step)))
            elif msg.goal_seq > 0:
                goals.setdefault(int(_NAV.match(conn.topic)[1]), set()).add(int(msg.goal_seq))
    return observations, goals


def _rows(path, columns):
    with open(path, newline='') as f:
        reader = csv.DictReader(f)
        return [tuple(int(row[c]) for c in columns) for row in reader]


def bag_gap(bag, run_dir):
    """Return {'observations': in the controller's observations.csv, 'observations_in_bag',
    'observations_missing', 'missing' [(robot, step)] (the first MAX_LISTED), 'goals': the
    controller's decisions, 'goals_in_bag', 'goals_missing'}; raise OSError or ValueError when
    a file cannot be read."""
    run_dir = Path(run_dir)
    observations, goals = bag_contents(bag)
    held = set(_rows(run_dir / 'observations.csv', ('robot', 'step')))
    decided = {}
    for (robot,) in _rows(run_dir / 'decisions.csv', ('robot',)):
        decided[robot] = decided.get(robot, 0) + 1
    missing = sorted(held - observations)
    goals_missing = sum(max(0, n - len(goals.get(r, ()))) for r, n in decided.items())
    return {'observations': len(held), 'observations_in_bag': len(held & observations),
            'observations_missing': len(missing), 'missing': [list(m) for m in
                                                              missing[:MAX_LISTED]],
            'goals': sum(decided.values()),
            'goals_in_bag': sum(decided.values()) - goals_missing,
            'goals_missing': goals_missing}


def gap_line(bag, gap):
    """Return the one line that says what the bag lacks ('' when it lacks nothing)."""
    if not gap['observations_missing'] and not gap['goals_missing']:
        return ''
    return (f'bag {bag}: lacks {gap["observations_missing"]} of {gap["observations"]} '
            f'observations and {gap["goals_missing"]} of {gap["goals"]} goals the controller '
            f"has (the recorder stopped, or fell behind its publishers' histories); see "
            f'bag_gap in metrics.json')
