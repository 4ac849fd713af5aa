"""A decentralised run for the page: each robot's own map over the replay, and who could hear whom.

Each robot's map comes from peers.csv (a headless decentralised run, runs.files.PEERS_HEADER):
the views it held, in the order it got them, replayed as a timeline of its own (sim.timeline;
its budgets the team's divided by the team size, so that the page stays within about twice a
central one's). ``held_step`` says from which step of the team's replay each of those views is
in the robot's map. A view is observations.csv's row (view_robot, view_step), described once
and shared by every map that holds it.

Who could hear whom: at each step of the replay, the pairs of robots that the core's radio
reach test (core.radio.Radio.hears: range, and occupied cells between them with
radio_blocking) passes, with the run's radio parameters, at the robots' true positions at the
time of that step's view. Those are trajectory.csv's rows as the headless runner's radio reads
its paths (a robot is at its last row at or before the time; the time of step k is
coverage_curve.csv's k-th t_s, step 0 is t = 0); without those files, each robot's latest view
pose by that step (the notes say so). Loss, latency and bandwidth decide what a message that is
in reach becomes, not whether two robots are in contact: they are not drawn.

A ROS launch (viscover launch --decentralised) has no peers.csv: each robot's node writes only
its own views to robot_<i>/observations.csv, not the peers' views it fused nor when it fused
them, so the page cannot show its map over the replay (the notes say so).
"""

import csv
from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

from viscover_ros.core.radio import Radio, RadioConfig
from viscover_ros.runs.files import PEERS_HEADER
from viscover_ros.sim.timeline import build_timeline, describe_views
from viscover_ros.view.inputs import csv_lines, ViewError

DECENTRALISED = 'decentralised'
TRUE_POSITIONS = 'true positions at each view (trajectory.csv, coverage_curve.csv)'
VIEW_POSITIONS = "each robot's latest view pose"
NO_PEERS_ROS = ("each robot's map: a decentralised robot's node writes only its own views to "
                "its observations.csv (not its peers' views it fused, nor when), so each "
                "robot's map cannot be shown over the replay")


@dataclass
class TeamView:
    """A decentralised run as the page shows it (see the module).

    maps: {robot: (Timeline of its map, held_step (J,) int64 the team step, 1..K, from which
    each of its J views is in it)}, every robot of the team, or {} when not known; positions:
    (K+1, R, 2) float64 [m] where each robot is at each step; placed: (K+1, R) bool (a
    position is known); contacts: K+1 lists of the pairs (a, b), a < b, in radio contact;
    radio: the core.radio.RadioConfig; position_source: what ``positions`` are.
    """

    maps: dict
    positions: np.ndarray
    placed: np.ndarray
    contacts: list
    radio: RadioConfig
    position_source: str


def _int(text):
    value = float(text)
    if not value.is_integer():
        raise ValueError('not an integer')
    return int(value)


def read_peers(path, robots, obs):
    """Return the rows of peers.csv as (robot, view_robot, view_step, t_s, team_step) tuples.

    robots: the team size; obs: (K, 6) rows of observations.csv. A row names a view of
    observations.csv, held by a robot of the team once, at a team step from that view's own
    (1..K), not earlier than that robot's previous row. Raises ViewError (one line naming the
    file and the line) otherwise.
    """
    row_of = {(int(r), int(s)): k for k, (r, s) in enumerate(obs[:, :2], start=1)}
    steps = len(obs)
    out, seen, last = [], set(), {}
    for line, row in csv_lines(path, PEERS_HEADER):
        where = f'{path}, line {line}'
        try:
            if len(row) != len(PEERS_HEADER):
                raise ValueError('width')
            r, vr, vs, team = (_int(row[i]) for i in (0, 1, 2, 4))
            t = float(row[3])
            if not (0 <= r < robots and 0 <= vr < robots and vs >= 0
                    and math.isfinite(t) and t >= 0.0 and 1 <= team <= steps):
                raise ValueError('range')
        except ValueError:
            raise ViewError(f'{where}: expected robot,view_robot,view_step,t_s,'
                            f'team_step: robots below {robots}, a step >= 0, a time '
                            f'>= 0 [s] and a team step from 1 to {steps}') from None
        taken = row_of.get((vr, vs))
        if taken is None:
            raise ViewError(f'{where}: robot {vr} view {vs} is not in observations.csv')
        if team < taken or team < last.get(r, 0):
            raise ViewError(f'{where}: team step {team} is before the view was taken '
                            f"(step {taken}) or before robot {r}'s previous row")
        if (r, vr, vs) in seen:
            raise ViewError(f'{where}: robot {r} holds robot {vr} view {vs} twice')
        seen.add((r, vr, vs))
        last[r] = team
        out.append((r, vr, vs, t, team))
    return out


def robot_maps(scene, params, obs, rows, robots, max_voxels, max_changes, observations):
    """Return {robot: (Timeline, held_step (J,) int64)} of each robot's map (see TeamView).

    obs: (K, 6) observations.csv; rows: read_peers' rows; observations: the K Observations of
    obs's poses (sim.timeline.describe_views), shared by every map.
    """
    row_of = {(int(r), int(s)): k for k, (r, s) in enumerate(obs[:, :2])}
    out = {}
    for robot in range(robots):
        mine = [row for row in rows if row[0] == robot]
        index = [row_of[(vr, vs)] for _, vr, vs, _, _ in mine]
        timeline = build_timeline(scene, params, obs[index, 2:5].reshape(-1, 3),
                                  max(1, max_voxels // robots), max(1, max_changes // robots),
                                  observations=[observations[k] for k in index])
        out[robot] = (timeline, np.array([row[4] for row in mine], dtype=np.int64))
    return out


def _trajectory_positions(folder, robots, steps):
    """Return ((K+1, R, 2) positions, (K+1, R) placed) from trajectory.csv and
    coverage_curve.csv (see the module); ValueError, KeyError or OSError if unreadable."""
    with open(Path(folder) / 'coverage_curve.csv', newline='') as f:
        times = np.r_[0.0, [float(row['t_s']) for row in csv.DictReader(f)]]
    if len(times) != steps + 1 or not np.all(np.isfinite(times)):
        raise ValueError(f'coverage_curve.csv has {len(times) - 1} rows for {steps} views')
    samples = {r: ([], []) for r in range(robots)}
    with open(Path(folder) / 'trajectory.csv', newline='') as f:
        for row in csv.DictReader(f):
            r = int(row['robot'])
            if r not in samples:
                raise ValueError(f'trajectory.csv: robot {r} is not of the team')
            samples[r][0].append(float(row['t_s']))
            samples[r][1].append((float(row['x']), float(row['y'])))
    positions = np.zeros((steps + 1, robots, 2))
    placed = np.zeros((steps + 1, robots), dtype=bool)
    for r, (t, xy) in samples.items():
        t, xy = np.asarray(t), np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if np.any(np.diff(t) < 0) or not np.all(np.isfinite(xy)):
            raise ValueError(f'trajectory.csv: robot {r} goes back in time or is not finite')
        k = np.searchsorted(t, times, side='right') - 1  # the radio's reading of a path
        placed[:, r] = k >= 0
        positions[placed[:, r], r] = xy[k[placed[:, r]]]
    return positions, placed


def _view_positions(obs, robots):
    """Return ((K+1, R, 2), (K+1, R) bool): each robot's latest view pose by each step."""
    positions = np.zeros((len(obs) + 1, robots, 2))
    placed = np.zeros((len(obs) + 1, robots), dtype=bool)
    for k, row in enumerate(obs, start=1):
        positions[k], placed[k] = positions[k - 1], placed[k - 1]
        positions[k, int(row[0])] = row[2:4]
        placed[k, int(row[0])] = True
    return positions, placed


def contact_pairs(radio, positions, placed):
    """Return, per step, the pairs (a, b), a < b, of placed robots that ``radio``
    (core.radio.Radio) says hear each other at positions (K+1, R, 2) [m]."""
    memo = {}
    out = []
    robots = positions.shape[1]
    for where, known in zip(positions, placed):
        pairs = []
        for a in range(robots):
            for b in range(a + 1, robots):
                if not (known[a] and known[b]):
                    continue
                key = (*where[a], *where[b])
                if key not in memo:
                    memo[key] = radio.hears(where[a], where[b])
                if memo[key]:
                    pairs.append((a, b))
        out.append(pairs)
    return out


def read_team(folder, metrics, params, scene, obs, robots, max_voxels, max_changes):
    """Return (TeamView, notes, the K Observations described or None) of a decentralised run
    folder, or (None, [], None) for a central one. Raises ViewError for a bad peers.csv."""
    if params.get('team_mode') != DECENTRALISED:
        return None, [], None
    folder = Path(folder)
    notes = []
    maps, observations = {}, None
    if (folder / 'peers.csv').is_file():
        rows = read_peers(folder / 'peers.csv', robots, obs)
        observations = describe_views(scene, params, obs[:, 2:5])
        maps = robot_maps(scene, params, obs, rows, robots, max_voxels, max_changes,
                          observations)
    elif metrics.get('engine') == 'ros':
        notes.append(NO_PEERS_ROS)
    else:
        notes.append("each robot's map: no peers.csv (a run of an earlier version?)")
    source = TRUE_POSITIONS
    try:
        positions, placed = _trajectory_positions(folder, robots, len(obs))
    except (OSError, KeyError, TypeError, ValueError) as exc:
        positions, placed = _view_positions(obs, robots)
        source = VIEW_POSITIONS
        if metrics.get('engine') != 'ros':
            notes.append(f'radio contact: {" ".join(str(exc).split())}; drawn at {source}')
    config = RadioConfig.from_params(params)
    radio = Radio(config, scene.occupancy, {})  # no messages are sent: no loss streams
    team = TeamView(maps, positions, placed, contact_pairs(radio, positions, placed), config,
                    source)
    return team, notes, observations
