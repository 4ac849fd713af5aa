"""What the coverage controller node says of its run: the run files, its stats and markers.

``RunRecord`` is what the run files hold, kept as views are fused and goals decided: each
robot's tally (core.tally, the one the headless episode keeps too), the rows of
observations.csv and decisions.csv, and each robot's last pose and goal. ``Outputs`` publishes
the map and the scene once, coverage/stats every stats_period (with coverage/voxels when the
map changed, and coverage/markers when a subscriber is there to see them), and brings the run
files up to date: metrics.json rewritten, the CSV files appended to (each written whole,
atomically, the first time in this process: after a restart from the checkpoint, a row a kill
cut short is gone). The node calls them with its lock held, except where a method says.
"""

from pathlib import Path
import time

import numpy as np
from visualization_msgs.msg import MarkerArray

from viscover_interfaces.msg import CoverageStats, RobotStats
from viscover_ros.core.metrics import team_metrics
from viscover_ros.core.tally import RobotTally
from viscover_ros.ros import convert
from viscover_ros.ros.qos import LATCHED, RELIABLE
from viscover_ros.ros.request_timing import TIMING_FILE, TIMING_HEADER
from viscover_ros.runs.files import csv_text, DECISIONS_HEADER, OBSERVATIONS_HEADER
from viscover_ros.util import atomic


class RunRecord:
    """The content of the run files: tallies, observation and decision rows, poses, goals."""

    def __init__(self):
        self.tallies = {}  # robot -> RobotTally
        self.rows = []  # observations.csv, in fusion order
        self.decisions = []  # decisions.csv
        self.last_pose = {}  # robot -> (x, y, yaw) of its last view
        self.last_goal = {}  # robot -> (x, y, yaw) of its last goal
        self.heat = None  # (cells (K, 2), utility (K,)) of the last decision
        self.restored = 0  # observations the run came back with from its checkpoint

    def track(self, robot):
        """Start a tally for ``robot``."""
        self.tallies.setdefault(robot, RobotTally(robot))

    def fused(self, view):
        """Note the fused core.intake.View ``view``."""
        self.tallies[view.robot].observed(view.distance, view.turning)
        self.rows.append((view.robot, view.step, *view.pose, view.distance))
        self.last_pose[view.robot] = view.pose

    def decided(self, robot, pose, decision, wall, nav):
        """Note the goal ``decision`` given to ``robot`` at ``pose`` (x, y, yaw) at ``wall``
        [s] since the epoch; nav: the map's Navigator."""
        tally = self.tallies[robot]
        tally.decided(pose, decision, nav)
        self.last_pose.setdefault(robot, pose)
        self.last_goal[robot] = decision.goal
        # step: its moves so far, the view it decided from (as the headless decisions.csv)
        self.decisions.append((robot, tally.moves, wall, *decision.goal,
                               decision.utility, decision.reward, decision.move_cost,
                               decision.candidates))

    def restore(self, rows, decisions):
        """Take the rows of a checkpoint back (and each robot's last pose from them)."""
        self.rows, self.decisions = rows, decisions
        self.restored = len(rows)
        for robot, _, *pose, _ in rows:
            self.last_pose[robot] = tuple(pose)


class Outputs:
    """The node's publishers of the map, scene, stats, voxels and markers, and its run files.

    node: the CoverageControllerNode (its ctrl, team, intake, record, timing, params, scene).
    """

    def __init__(self, node):
        self.node = node
        self.map_pub = node.create_publisher(convert.OccupancyGridMsg, 'map', LATCHED)
        self.scene_pub = node.create_publisher(convert.PointCloud2, 'scene/points', LATCHED)
        self.voxels_pub = node.create_publisher(convert.PointCloud2, 'coverage/voxels', LATCHED)
        self.stats_pub = node.create_publisher(CoverageStats, 'coverage/stats', RELIABLE)
        self.markers_pub = node.create_publisher(MarkerArray, 'coverage/markers', LATCHED)
        self.run_dir = node.params['run_dir']
        self.written = {}  # run file -> rows already in it (the rest is appended)
        self.voxels_dirty = True  # coverage/voxels is due (the map changed)
        self.files_dirty = False  # the run files are due
        self.markers_dirty = True  # coverage/markers is due (once a subscriber is there)
        self.requests = 0  # next_goal requests taken, and refused
        self.rejected = 0
        self.lag_max = 0.0  # [s] the largest delay of a fused view since the last stats
        self.points_window = (time.monotonic(), 0)  # ([s, steady], points fused) since then

    def mark(self, voxels=False, files=False, markers=False):
        """Say what changed: the map (coverage/voxels is due), the run files, the markers."""
        self.voxels_dirty |= voxels
        self.files_dirty |= files
        self.markers_dirty |= markers

    def fused(self, lag, points):
        """Count a fused view of ``points`` points that arrived ``lag`` [s] after its stamp
        (None: unstamped)."""
        if lag is not None:
            self.lag_max = max(self.lag_max, lag)
        start, n = self.points_window
        self.points_window = (start, n + points)
        self.mark(voxels=True, files=True)

    def wants_markers(self):
        """Return True when coverage/markers has a subscriber (they cost, see stats)."""
        return self.markers_pub.get_subscription_count() > 0

    def publish_scene(self):
        """Publish the map and the scene's points, once (both latched)."""
        node = self.node
        stamp = node.get_clock().now().to_msg()
        self.map_pub.publish(convert.occupancy_msg(node.scene.occupancy, node.frame, stamp))
        self.scene_pub.publish(convert.xyz_cloud(node.scene.points, node.frame, stamp))

    def metrics(self):
        """Return the metrics.json document of the fused map."""
        node = self.node
        ctrl, p = node.ctrl, node.params
        per_robot = [dict(node.record.tallies[r].entry(p['max_travel'], p['turn_energy']),
                          lost=ctrl.records[r].lost,
                          stopped=node.team.members[r].stopped_reason())
                     for r in ctrl.robot_ids]
        return team_metrics(ctrl.team, per_robot, p,
                            {'scene': str(node.scene_dir), 'engine': 'ros',
                             'observations_dropped': dict(sorted(
                                 node.intake.drops.counts.items())),
                             'points_dropped': node.intake.points_dropped,
                             'observations_missed': node.intake.missed(),
                             'robots_lost': [r for r in ctrl.robot_ids if ctrl.records[r].lost],
                             'restored_observations': node.record.restored,
                             'signing': node.signing.enabled,
                             'untrusted': node.signing.counts(),
                             'storage_errors': node.storage.lines()},
                            terrain=ctrl.terrain)

    def write_run(self):
        """Bring metrics.json, observations.csv, decisions.csv and the timing file up to date
        when they are due.

        A file that cannot be written (a full, read-only or vanished run folder) is reported
        (ros/storage.py) and tried again when the files are next due; the node goes on. A CSV
        file whose append failed is written whole next time (the append may have left half a
        row)."""
        if not self.run_dir or not self.files_dirty:
            return
        node = self.node
        path = Path(self.run_dir) / 'metrics.json'
        try:
            atomic.write_json(path, self.metrics())
        except OSError as exc:
            node.storage.failed(exc, path, 'metrics.json not written; the run goes on')
        for name, header, rows in (('observations.csv', OBSERVATIONS_HEADER, node.record.rows),
                                   ('decisions.csv', DECISIONS_HEADER, node.record.decisions),
                                   (TIMING_FILE, TIMING_HEADER, node.timing.rows)):
            path = Path(self.run_dir) / name
            done = self.written.pop(name, None)
            n = len(rows)
            try:
                if done is None or not path.exists():
                    atomic.write_text(path, csv_text(header, rows[:n]))
                elif n > done:
                    with open(path, 'a') as f:
                        f.write(csv_text(header, rows[done:n], with_header=False))
            except OSError as exc:
                node.storage.failed(exc, path, f'{name} not written; the run goes on')
                continue
            self.written[name] = n
        self.files_dirty = False

    def publish_stats(self, final=False):
        """Publish coverage/stats (and coverage/voxels when the map changed, the markers when
        due and watched) after bringing the run files up to date; takes the node's lock.

        final: the last stats of this controller (at shutdown), marked so."""
        node = self.node
        with node.lock:
            self.write_run()
            m = self.metrics()
            voxels = self._voxels() if self.voxels_dirty else None
            self.voxels_dirty = False
            lag, self.lag_max = self.lag_max, 0.0
            start, points = self.points_window
            now = time.monotonic()
            self.points_window = (now, 0)
            robots = [(r, node.team.members[r].finished, node.team.members[r].state,
                       len(node.ctrl.records[r].blacklist), node.ctrl.records[r].requests)
                      for r in node.ctrl.robot_ids]
            # built only for a subscriber (a large team's frusta are costly, see
            # docs/performance.md): they stay due until one comes (the topic is latched)
            markers = None
            if self.markers_dirty and self.wants_markers():
                markers = self._markers()
                self.markers_dirty = False
        msg = self._stats(m, robots, lag, points / max(now - start, 1e-9), final)
        self.stats_pub.publish(msg)
        if markers is not None:
            self.markers_pub.publish(markers)
        if voxels is not None:
            full, psi, n = voxels
            self.voxels_pub.publish(convert.xyz_cloud(
                node.scene.grid.centres(full), node.frame, msg.header.stamp,
                {'rgb': convert.coverage_rgb(psi), 'coverage': psi, 'observations': n}))

    def _voxels(self):
        """Return (ids (K,), coverage (K,), observations (K,) float32) of the voxels ever
        seen full."""
        team = self.node.ctrl.team
        full = np.flatnonzero(team.n)
        return full, team.psi()[full], team.n[full].astype(np.float32)

    def _stats(self, m, robots, lag, points_per_s, final):
        """Return the CoverageStats of metrics ``m`` and robots [(id, finished, state,
        blacklisted cells, requests)]."""
        node = self.node
        msg = CoverageStats()
        msg.header.frame_id = node.frame
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.strategy = node.ctrl.strategy
        for key in ('voxels_observed', 'voxels_full', 'voxels_empty', 'distance_m',
                    'rotations', 'voxels_above_terrain', 'energy_m', 'turning_rad',
                    'observations_missed'):
            setattr(msg, key, m[key])
        for key in ('voxels_per_metre', 'mean_coverage', 'coverage_deviation',
                    'voxels_per_energy'):
            setattr(msg, key, float('nan') if m[key] is None else m[key])
        msg.observations_fused = m['observations']
        msg.observations_dropped = sum(m['observations_dropped'].values())
        msg.points_dropped = node.intake.points_dropped
        msg.requests = self.requests
        msg.requests_rejected = self.rejected
        msg.fusion_lag_max_s = float(lag)
        msg.fused_points_per_s = points_per_s
        msg.restored_observations = node.record.restored
        msg.signing = node.signing.enabled
        for stream, reasons in m['untrusted'].items():
            for why, n in reasons.items():
                msg.untrusted_kinds.append(f'{stream} {why}')
                msg.untrusted_counts.append(n)
        msg.untrusted = sum(msg.untrusted_counts)
        msg.final = final
        for (r, finished, state, blacklisted, requests), entry in zip(robots, m['per_robot']):
            msg.robots.append(RobotStats(
                robot_id=r, lost=bool(entry['lost']), finished=finished,
                distance_m=entry['distance_m'], observations=entry['observations'],
                requests=requests, rotations=entry['rotations'], blacklisted=blacklisted,
                state=state))
        return msg

    def _markers(self):
        """Return the MarkerArray of the robots and the last decision."""
        node = self.node
        ctrl, record, grid = node.ctrl, node.record, node.scene.grid
        robots = []
        for r in ctrl.robot_ids:
            pose = record.last_pose.get(r)
            if pose is None:
                continue
            state = ('lost' if ctrl.records[r].lost
                     else 'stopped' if node.team.members[r].finished else 'running')
            robots.append((r, pose, record.last_goal.get(r) if state == 'running' else None,
                           ctrl.camera.frustum(pose), state))
        cells = utility = None
        if record.heat is not None:
            cells, utility = record.heat
            cells = np.column_stack(grid.cell_centre(cells[:, 0], cells[:, 1]))
        return convert.coverage_markers(robots, cells, utility, grid.size, ctrl.camera.height,
                                        node.frame, node.get_clock().now().to_msg())
