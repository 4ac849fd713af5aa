"""The coverage controller node's durability: its checkpoints, and the acknowledgements.

With a checkpoint file (parameter checkpoint) the node's whole state is saved: the core
controller's maps and records (lost and stopped robots too), the team's members, the robots'
tallies, the rows of the run files, the steps taken in and the counts of what was dropped (and,
for a decentralised robot's node, the views it holds, which its map is made of). It
is saved after checkpoint_every fusions (at most every checkpoint_period), and at once at every
change of a robot's state, and restored at start, so that a killed controller comes back where
it was. A checkpoint is taken under the node's lock and written in a thread of its own: the
fusions and decisions go on meanwhile, and one thread keeps the writes in order.

The node tells the senders (ros/observation_sender.py) on observations/ack
(viscover_interfaces/ObservationAck, reliable) which views it holds for good: with a checkpoint,
once one that holds them is written; without one, once they are processed. The senders resend
the rest, so that a view is lost neither with a message nor with a killed controller.
"""

from concurrent.futures import ThreadPoolExecutor
import math
from pathlib import Path
import threading
import time

import numpy as np

from viscover_interfaces.msg import ObservationAck
from viscover_ros.ros.observation_sender import ACK_QOS, ack_topic
from viscover_ros.runs import checkpoint
from viscover_ros.runs.files import DECISIONS_HEADER, OBSERVATIONS_HEADER


class Durability:
    """The node's checkpoints and acknowledgements (see the module).

    node: the CoverageControllerNode: its params, ctrl, team, queue, intake and record are
    what a checkpoint holds; ``track(robot)`` wires a robot that had joined before a restart.
    """

    def __init__(self, node):
        p = node.params
        self.node = node
        self.path = p['checkpoint']  # '' for none
        self.every = p['checkpoint_every']
        self.period = p['checkpoint_period']
        # the run's tables go to append-only files beside the checkpoint (TableFiles)
        self.table_files = checkpoint.TableFiles(self.path) if self.path else None
        # the rows of the run files, packed for the checkpoint (robot, step, candidates: ints)
        self.row_table = checkpoint.Table(len(OBSERVATIONS_HEADER), ints=(0, 1))
        self.decision_table = checkpoint.Table(len(DECISIONS_HEADER),
                                               ints=(0, 1, len(DECISIONS_HEADER) - 1))
        # a decentralised robot's views, append-only: (robot, step, bytes) and their bytes
        self.view_index = checkpoint.Table(3, ints=(0, 1, 2))
        self.view_index_rows = []
        self.view_bytes = checkpoint.ByteTable()
        self.view_data = []
        self.since = 0  # fusions since the last checkpoint
        self.last = -math.inf  # [s, steady clock] when the last checkpoint was taken
        self.unacked = set()  # robots whose senders have not been told what is held
        self.ack_lock = threading.Lock()  # unacked (the writer thread takes only this one)
        self.sign_lock = threading.Lock()  # acknowledgements signed and published in order
        self.writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix='checkpoint')
        self.ack_pub = node.create_publisher(ObservationAck, ack_topic(
            node.resolve_topic_name('observations')), ACK_QOS)

    def configure(self, changes):
        """Take live changes of checkpoint_every and checkpoint_period ({name: value})."""
        self.every = changes.get('checkpoint_every', self.every)
        self.period = changes.get('checkpoint_period', self.period)

    def identity(self):
        """Return what a checkpoint must match to be restored: the same scene, strategy,
        team and voxels."""
        p = self.node.params
        return {'scene': str(self.node.scene_dir), 'strategy': p['strategy'],
                'robots': int(p['robots']), 'voxels': self.node.scene.grid.n_voxels}

    def restore(self):
        """Restore the node from its checkpoint file, when there is one."""
        if not self.path or not Path(self.path).exists():
            return
        node = self.node
        extra = checkpoint.load(Path(self.path), node.ctrl, self.identity(), self.table_files)
        for r in node.ctrl.robot_ids:
            node.track(r)  # a robot that had joined before the restart
        for r, saved in extra['tally'].items():
            node.record.tallies[int(r)].load(saved)
            node.team.members[int(r)].load(saved)
        node.queue.processed = {int(r): v for r, v in extra['processed'].items()}
        node.intake.steps = {int(r): checkpoint.from_runs(v) for r, v in extra['steps'].items()}
        node.record.restore(self.row_table.rows(extra['rows']),
                            self.decision_table.rows(extra['decisions']))
        node.intake.drops.counts = dict(extra['dropped'])
        node.intake.points_dropped = extra['points_dropped']
        node.intake.run_started = extra.get('run_started', node.intake.run_started)
        if node.link is not None and 'peer' in extra:  # a decentralised robot's holdings
            index = self.view_index.rows(extra.get('peer_views', np.zeros((0, 3))))
            data = checkpoint.ByteTable.split(extra.get('peer_bytes', np.zeros((0, 1))),
                                              [n for _, _, n in index])
            node.link.agent.load(extra['peer'], [((r, s), d) for (r, s, _), d in
                                                 zip(index, data)])
        for robot, step, *_, distance in node.record.rows:
            node.intake.odometers.add(robot, step, distance)

    def save(self, wait=True):
        """Take a checkpoint (the node's lock held) and write it in the writer thread.

        wait: return once it is written (a robot that stops, is lost or is back: that record
        is never lost); else return at once (after fusions, at most every checkpoint_period).
        Once written, the senders are told which observations it holds (acknowledged).
        """
        if not self.path:
            return
        node = self.node
        intake, record = node.intake, node.record
        extra = {'tally': {str(r): {**t.to_dict(), **node.team.members[r].to_dict()}
                           for r, t in record.tallies.items()},
                 'processed': {str(r): v for r, v in node.queue.processed.items()},
                 'steps': {str(r): checkpoint.runs(v) for r, v in intake.steps.items()},
                 'dropped': dict(intake.drops.counts),
                 'points_dropped': intake.points_dropped, 'run_started': intake.run_started}
        tables = {'rows': self.row_table.array(record.rows),
                  'decisions': self.decision_table.array(record.decisions)}
        if node.link is not None:  # the views a decentralised robot's map is made of
            extra['peer'] = node.link.agent.to_dict()
            tables.update(self._views(node.link.agent))
        snap = checkpoint.snapshot(node.ctrl, self.identity(), extra, tables)
        with self.ack_lock:
            acks = {r: intake.steps[r].copy() for r in self.unacked}
            self.unacked = set()
        self.since = 0
        self.last = time.monotonic()
        job = self.writer.submit(self._write, snap, acks)
        if wait:
            job.result()

    def _views(self, agent):
        """Return the tables of the views ``agent`` holds, in the order it took them (only
        those taken since the last checkpoint are converted, and appended to the files)."""
        for key in agent.taken[len(self.view_data):]:
            data = agent.hold[key]
            self.view_index_rows.append((key[0], key[1], len(data)))
            self.view_data.append(data)
        return {'peer_views': self.view_index.array(self.view_index_rows),
                'peer_bytes': self.view_bytes.array(self.view_data)}

    def fused(self):
        """Count a fusion; take a checkpoint in the background when one is due (lock held)."""
        self.since += 1
        self.save_if_due()

    def save_if_due(self):
        """Take a checkpoint in the background when fusions made one due (lock held)."""
        # due after checkpoint_every fusions, or when a sender waits for its acknowledgement
        due = self.since >= self.every or self.unacked
        if due and self.path and time.monotonic() - self.last >= self.period:
            self.save(wait=False)

    def held(self, robot):
        """``robot``'s views are processed: acknowledge them now, or with the next checkpoint
        when there is one (lock held)."""
        if self.path:
            with self.ack_lock:
                self.unacked.add(robot)
        else:
            self._acknowledge(robot, self.node.intake.steps[robot])

    def close(self):
        """Wait for the writes under way, and end the writer thread."""
        self.writer.shutdown(wait=True)

    def _write(self, snap, acks):
        """The writer thread: write a snapshot, then acknowledge what it holds."""
        try:
            checkpoint.write(self.path, snap, self.table_files)
        except (OSError, checkpoint.CheckpointError) as exc:
            # not acknowledged: the senders keep those observations and send them again; the
            # map stays in memory and the node goes on (a full disk is said, not fatal)
            if isinstance(exc, OSError):
                self.node.storage.failed(exc, self.path, 'checkpoint not written; the map is '
                                         'kept in memory, the views stay unacknowledged')
            else:
                self.node.get_logger().error(f'checkpoint {self.path} not written: {exc}',
                                             throttle_duration_sec=10.0)
            with self.ack_lock:
                self.unacked.update(acks)
            return
        for robot, steps in acks.items():
            self._acknowledge(robot, steps)

    def _acknowledge(self, robot, steps):
        """Tell the senders which observations of ``robot`` are held: ``steps`` (set)."""
        msg = ObservationAck()
        msg.header.frame_id = self.node.frame
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.robot_id = int(robot)
        n = 0
        while n in steps:
            n += 1
        top = max(steps) + 1 if steps else 0
        msg.next_step = n
        msg.received_until = top
        if top > n:
            msg.missing = [s for s in range(n, top) if s not in steps]
        with self.sign_lock:  # signed and sent in timestamp order (the sender refuses replays)
            self.ack_pub.publish(self.node.signing.sign(msg, robot))
