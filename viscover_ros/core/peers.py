"""A decentralised team: each robot keeps its own map and planner and tells its peers what matters.

The paper's next step ("each robot maintains its own visual map and exchanges with peers only
relevant information"). Every robot has a CoverageController of its own (the same fusion,
planner and reward as the central one; strategy coordinated, or coordinated_plus to share
goals). It fuses its own view at once and broadcasts it (core.peer_codec: the pose and the
ids of the points in view) with a summary of the views it holds. Through the radio
(core.radio: range, blocking walls, loss, latency, bandwidth) a peer that hears it fuses the
view into its map. The fused map is a sum over views, so views merge in any order without
conflict; each is known by (robot, step) and fused once.

When a robot hears a summary that lacks views it holds (a peer that was out of range, or lost
a message), it sends that peer the missing views (a sync, to that peer only), with its own
summary, so the peer sends back what it lacks in turn: robots that meet again catch up on what
each missed, and views travel on from robot to robot. A view pushed to a peer is not pushed
again for RESEND seconds (it may still be on its way).

With coordinated_plus each robot also broadcasts the goal it committed to and the cell it
planned from (an Intent); a peer that hears it holds it as a reservation, as the central
coordinated_plus does, until the robot's next view or the reservation_timeout. Intents and
views of one robot carry the robot's step, so an old view relayed late never undoes a newer
goal.

With unlimited range, no loss and no latency every robot's map is the central team's map
whenever it decides, so the team decides exactly as the central controller would; with range
0 every robot is alone, as in uncoordinated (test/test_peers.py pins both).

Deterministic: one seeded loss stream per sender; messages in flight are delivered in the
order of their arrival time, then of their sending.
"""

import base64
from dataclasses import dataclass
import heapq

import numpy as np

from viscover_ros.core.controller import (
    ControllerConfig,
    CoverageController,
    generator,
    Reservation,
    STREAM_RADIO,
)
from viscover_ros.core.peer_codec import (
    decode_intent,
    decode_summary,
    decode_view,
    encode_intent,
    encode_summary,
    encode_view,
    Intent,
    PeerView,
    raw_size,
)
from viscover_ros.core.radio import Radio, RadioConfig
from viscover_ros.core.visibility import voxels_in_view
from viscover_ros.util.errors import ConfigError

PEER_STRATEGIES = ('coordinated', 'coordinated_plus')
RESEND = 2.0  # [s] before a view pushed to a peer is pushed to it again
MESSAGE_HEADER = 8  # [bytes] kind, sender, lengths


@dataclass
class Message:
    """What one robot sends: ``views`` (encoded PeerViews), its holding ``summary`` and an
    ``intent`` (encoded; b'' for none). kind: 'view', 'intent', 'sync' or 'summary' (a
    summary alone, which a node sends as a heartbeat)."""

    kind: str
    sender: int
    views: tuple = ()
    summary: bytes = b''
    intent: bytes = b''

    @property
    def nbytes(self):
        """Return its size on the radio [bytes]."""
        return (MESSAGE_HEADER + sum(len(v) for v in self.views) + len(self.summary)
                + len(self.intent))


class PeerAgent:
    """One robot's side of the exchange: its own map and what it tells and asks its peers.

    robot: its id; ctrl: its own CoverageController (its map, its planner); scene: the
    scene.model.Scene (a view that travels as point ids is described from its points);
    intents: share goals (coordinated_plus); described: {(robot, step): Observation}, a cache
    of views already described that agents of one process share (None: its own).

    The agent makes Messages and takes them; who carries them (core.radio in the headless
    runner, topics in the ROS graph) is not its business. Its state: hold {(robot, step):
    encoded view}, steps {robot: set of steps} the same by robot, latest {robot: (step,
    order)} the newest view or intent heard of each robot, taken [(robot, step)] the keys of
    hold in the order it took them, known {peer: summary} the last
    summary heard of each, pushed {(peer, key): time} views sent to a peer, asked {peer:
    time} summaries sent to one. on_hold: None, or callable(key) called once for every view
    it holds (fuses) from now on, in that order (the headless runner's peers.csv).
    """

    def __init__(self, robot, ctrl, scene, intents, described=None):
        self.robot = int(robot)
        self.ctrl = ctrl
        self.scene = scene
        self.intents = bool(intents)
        self.described = {} if described is None else described
        self.hold, self.steps, self.latest = {}, {}, {}
        self.taken = []  # the keys of hold in the order they were taken
        self._summary = None  # the bytes of summary() while nothing new is held
        self.known, self.pushed, self.asked = {}, {}, {}
        self.bytes_sent = self.messages_sent = self.views_relayed = 0
        self.step = -1  # its own last view's step
        self.order = 0  # intents sent since that view
        self.on_hold = None

    def add(self, key, data):
        """Take the encoded view ``key`` = (robot, step); return True when it is new."""
        if key in self.hold:
            return False
        self.hold[key] = data
        self.taken.append(key)
        self.steps.setdefault(key[0], set()).add(key[1])
        self._summary = None
        if self.on_hold is not None:
            self.on_hold(key)
        return True

    def to_dict(self):
        """Return what a checkpoint keeps of it besides its views, JSON-ready: the newest
        word of each robot and its own last step. The views (``taken``, in the order it took
        them, each with ``hold[key]``, its bytes) only ever grow: a checkpoint appends the new
        ones to a table file instead (ros/controller_durability.py), so that its cost does not
        grow with all the team's views held."""
        return {'latest': [[r, a, b] for r, (a, b) in sorted(self.latest.items())],
                'step': self.step}

    def load(self, saved, views=()):
        """Take the values of ``to_dict`` back, and ``views`` [((robot, step), bytes)] in
        the order they were taken (the map they were fused in is restored with them: nothing
        is fused here). An older checkpoint's ``hold`` (base64 in the JSON) is read too."""
        for key, data in views:
            self.add((int(key[0]), int(key[1])), bytes(data))
        for r, s, text in saved.get('hold', ()):
            self.add((int(r), int(s)), base64.b64decode(text))
        self.latest = {int(r): (int(a), int(b)) for r, a, b in saved['latest']}
        self.step = int(saved['step'])

    def summary(self):
        """Return the bytes of the summary of what it holds (kept until it holds more)."""
        if self._summary is None:
            self._summary = encode_summary(self.steps)
        return self._summary

    def sent(self, msg):
        """Count ``msg`` as sent."""
        self.bytes_sent += msg.nbytes
        self.messages_sent += 1

    def own_view(self, view, obs):
        """Fuse its own view (a PeerView, its step the next) described as ``obs``; return the
        view's bytes and the Message that broadcasts it. A view it holds already (a peer gave
        it back after a restart, and the camera sent it again) is not fused twice."""
        self.step = max(self.step, view.step)
        self.order = 0
        data = encode_view(view)
        if self.add(view.key, data):
            self.described[view.key] = obs
            self.ctrl.fuse(self.robot, view.pose, obs, view.stamp, view.distance, view.turning)
        return self.hold[view.key], Message('view', self.robot, (self.hold[view.key],),
                                            self.summary())

    def intent_message(self, now):
        """Return the Message of the goal it is committed to now (none: no goal), stamped
        ``now`` [s] unless the goal has its own stamp; None when goals are not shared."""
        if not self.intents:
            return None
        ctrl, r = self.ctrl, self.robot
        res = ctrl.reservations.get(r)
        self.order += 1
        intent = Intent(r, self.step, None, None, float(now), ctrl.positions.get(r), self.order)
        if res is not None:
            intent = Intent(r, self.step, tuple(float(v) for v in res.goal), tuple(res.cell),
                            res.stamp, ctrl.positions.get(r), self.order)
        return Message('intent', r, intent=encode_intent(intent))

    def receive(self, msg, now):
        """Take ``msg`` at ``now`` [s]; return the sync Message to send its sender back, or
        None. ValueError when it does not decode (nothing of it is taken then)."""
        views = [decode_view(data) for data in msg.views]
        intent = decode_intent(msg.intent) if msg.intent else None
        # every kind but an intent carries the sender's summary, empty when it holds nothing
        theirs = decode_summary(msg.summary) if msg.kind != 'intent' else None
        for data, view in zip(msg.views, views):
            if self.add(view.key, data):  # its own too: a robot restarted gets them back
                self._fuse(view)
        if intent is not None and intent.robot != self.robot:
            self._take_intent(intent)
        if theirs is None or msg.sender == self.robot:
            return None
        if theirs == self.steps:  # both hold the same views: neither lacks any
            self.known[msg.sender] = theirs
            return None
        return self._compare(msg.sender, theirs, now)

    def missing(self, theirs):
        """Return (views it holds that a peer of summary ``theirs`` lacks, whether the peer
        holds views it lacks)."""
        # set differences robot by robot: the same keys, in the same (robot, step) order, as
        # filtering every key held (which was most of a decentralised run's time)
        empty = set()
        lacks = [(r, step) for r in sorted(self.steps)
                 for step in sorted(self.steps[r] - theirs.get(r, empty))]
        wants = any(not steps <= self.steps.get(r, empty) for r, steps in theirs.items())
        return lacks, wants

    def _fuse(self, view):
        """Fuse a peer's view into its map; the newest view of a robot also ends that robot's
        reservation and says where it stands."""
        obs = view.obs if view.obs is not None else self.described.get(view.key)
        if obs is None:
            obs = self.ctrl.describe(view.pose, self.scene.points[view.ids])
            self.described[view.key] = obs
        if view.robot not in self.ctrl.records:
            self.ctrl.add_robot(view.robot)
        if view.robot == self.robot:
            current = view.step > self.step
            self.step = max(self.step, view.step)
        else:
            current = (view.step, 0) > self.latest.get(view.robot, (-1, 0))
            if current:
                self.latest[view.robot] = (view.step, 0)
        self.ctrl.fuse(view.robot, view.pose, obs, view.stamp, view.distance, view.turning,
                       current=current)

    def _take_intent(self, intent):
        """Hold a peer's goal as its reservation (or drop it), unless a newer word of that
        peer has arrived."""
        key = (intent.after, intent.order)
        if key <= self.latest.get(intent.robot, (-1, 0)):
            return
        self.latest[intent.robot] = key
        ctrl = self.ctrl
        if intent.robot not in ctrl.records:
            ctrl.add_robot(intent.robot)
        if intent.position is not None:
            ctrl.positions[intent.robot] = tuple(intent.position)
        if intent.goal is None:
            ctrl.reservations.pop(intent.robot, None)
            return
        cam = ctrl.camera
        goal = np.asarray(intent.goal, dtype=np.float64)
        ctrl.reservations[intent.robot] = Reservation(
            tuple(intent.cell), voxels_in_view(cam, ctrl.grid, cam.centre(goal),
                                               cam.axis(goal[2])), intent.stamp, goal=goal)

    def _compare(self, peer, theirs, now):
        """A summary from ``peer``: return the sync that sends it the views held here that it
        lacks and asks for what it holds and this robot lacks, or None."""
        self.known[peer] = theirs
        lacks, wants = self.missing(theirs)
        lacks = [key for key in lacks
                 if now - self.pushed.get((peer, key), -np.inf) >= RESEND]
        if not lacks and not (wants and now - self.asked.get(peer, -np.inf) >= RESEND):
            return None
        for key in lacks:
            self.pushed[(peer, key)] = now
        self.asked[peer] = now
        self.views_relayed += sum(1 for key in lacks if key[0] != self.robot)
        return Message('sync', self.robot, tuple(self.hold[k] for k in lacks), self.summary())


class PeerTeam:
    """The robots of a decentralised team and the radio between them, in one process (the
    headless runner; see the module).

    scene: scene.model.Scene; params: effective parameters; robots: the team's size;
    positions: callable(t [s]) -> {robot: (x, y) [m]}, where each robot truly is then.
    """

    def __init__(self, scene, params, robots, positions):
        check_strategy(params)
        config = ControllerConfig.from_params(params)
        self.scene = scene
        first = CoverageController(scene, config, robots)
        described = {}
        intents = config.strategy == 'coordinated_plus'
        self.robots = {0: PeerAgent(0, first, scene, intents, described)}
        for r in range(1, robots):
            self.robots[r] = PeerAgent(r, CoverageController(scene, config, robots, like=first),
                                       scene, intents, described)
        seed = int(params['seed'])
        self.radio = Radio(RadioConfig.from_params(params), scene.occupancy,
                           {r: generator(seed, STREAM_RADIO, r) for r in self.robots})
        self.positions = positions
        self.queue = []  # (arrival [s], sequence, receiver, Message)
        self.sequence = 0
        self.pending = {}  # robot -> time [s] of an intent not broadcast yet
        self.raw_bytes = []  # [bytes] of each view as camera_sim publishes it
        self.view_bytes = []  # [bytes] of each view as a peer gets it
        self.meetings = {}  # (a, b) -> (time opened, views both must hold)
        self.agreement = []  # [s] from a meeting to both robots holding what either held
        self.now = 0.0
        # peers.csv: (robot, view robot, view step, t [s], team step) of every view a robot
        # came to hold, in order; the team step counts the views taken by the team by then
        self.held = []
        self._at = (0.0, 0)  # (t [s], team step) of what is held now
        for r, me in self.robots.items():
            me.on_hold = lambda key, r=r: self.held.append((r, *key, *self._at))

    # ----------------------------------------------------------- what the episode calls

    def observe(self, robot, pose, ids, points, now, distance, turning):
        """Fuse ``robot``'s own view at ``now`` [s] from pose (x, y, yaw): ids (M,) of the
        scene's points, points (M, 3) [m] them; broadcast it; return its Observation."""
        self.deliver(now, robot)
        me = self.robots[robot]
        view = PeerView(robot, me.step + 1, tuple(float(v) for v in pose), float(now),
                        float(distance), float(turning), np.asarray(ids, dtype=np.int64))
        obs = me.ctrl.describe(pose, points)
        self._at = (float(now), len(self.view_bytes) + 1)  # this view is the team's next
        data, msg = me.own_view(view, obs)
        self.raw_bytes.append(raw_size(len(view.ids)))
        self.view_bytes.append(len(data))
        self._broadcast(robot, msg, now)
        return obs

    def next_goal(self, robot, pose, now):
        """Return ``robot``'s Decision from its own map (None: no goal), as
        CoverageController.next_goal; its goal is broadcast (coordinated_plus)."""
        self.deliver(now, robot)
        decision = self.robots[robot].ctrl.next_goal(robot, pose, now)
        self._intent_changed(robot, now)
        return decision

    def blacklist(self, robot, cell):
        """``robot`` gives ``cell`` up (its goal there); its peers drop its reservation."""
        self.robots[robot].ctrl.blacklist(robot, cell)
        self._intent_changed(robot, self.now)

    def record(self, robot):
        """Return ``robot``'s RobotRecord in its own controller."""
        return self.robots[robot].ctrl.record(robot)

    def deliver(self, now, robot=None):
        """Deliver every message that has arrived by ``now`` [s], in order; the intents of
        robots other than ``robot`` are broadcast first (a robot's event ends before the next
        robot's begins)."""
        self.now = max(self.now, float(now))
        self._flush(robot)
        while self.queue and self.queue[0][0] <= now:
            arrival, _, receiver, msg = heapq.heappop(self.queue)
            me = self.robots[receiver]
            self._at = (float(arrival), len(self.view_bytes))
            reply = me.receive(msg, arrival)
            if msg.kind != 'intent' and msg.sender != receiver:
                self._open_meeting(me, msg.sender, arrival)
            if reply is not None:
                self._broadcast(receiver, reply, arrival, to=msg.sender)
            self._check_meetings(receiver, msg.sender, arrival)

    def finish(self, now):
        """Broadcast what is left and return the team's radio figures (metrics.json 'peers')
        at ``now`` [s], the episode's end: what each robot sent, what its map holds against
        the team's, how long robots took to agree after they met."""
        self.deliver(now)
        union = set()
        for me in self.robots.values():
            union.update(me.hold)
        maps = self._maps()
        sent = sum(me.bytes_sent for me in self.robots.values())
        return {
            'radio': vars(self.radio.config).copy(),
            'views': len(self.view_bytes),
            'view_bytes_mean': _mean(self.view_bytes),
            'raw_view_bytes_mean': _mean(self.raw_bytes),
            'view_bytes_share': (sum(self.view_bytes) / sum(self.raw_bytes)
                                 if self.raw_bytes else 0.0),
            'bytes_sent': sent,
            'bytes_per_view': sent / max(1, len(self.view_bytes)),
            'messages': sum(me.messages_sent for me in self.robots.values()),
            'deliveries_lost': self.radio.lost,
            'views_relayed': sum(me.views_relayed for me in self.robots.values()),
            'per_robot': [{'robot': r, 'bytes_sent': me.bytes_sent,
                           'messages_sent': me.messages_sent,
                           'views_held': len(me.hold), 'views_of_team': len(union),
                           'voxels_observed': maps[r]} for r, me in self.robots.items()],
            'map_disagreement': _disagreement(maps, self._union_observed()),
            'meetings_agreed': len(self.agreement),
            'meetings_open': len(self.meetings),
            'agreement_s_median': float(np.median(self.agreement)) if self.agreement else None,
            'agreement_s_max': float(np.max(self.agreement)) if self.agreement else None,
        }

    # ---------------------------------------------------------------------- the radio

    def _broadcast(self, sender, msg, now, to=None):
        """Send ``msg`` from ``sender`` at ``now`` to every peer in reach (or to ``to``)."""
        where = self.positions(now)
        if to is not None:
            where = {sender: where[sender], to: where[to]}
        deliveries = self.radio.send(sender, where, msg.nbytes, now)
        if deliveries or to is not None:
            self.robots[sender].sent(msg)
        for d in deliveries:
            self.sequence += 1
            heapq.heappush(self.queue, (d.arrival, self.sequence, d.receiver, msg))

    def _intent_changed(self, robot, now):
        if self.robots[robot].intents:
            self.pending[robot] = now

    def _flush(self, robot):
        """Broadcast the pending intents of the robots other than ``robot``."""
        for r in sorted(self.pending):
            if r == robot:
                continue
            t = self.pending.pop(r)
            self._broadcast(r, self.robots[r].intent_message(t), t)

    # ------------------------------------------------------------------ the figures

    def _open_meeting(self, me, peer, now):
        pair = tuple(sorted((me.robot, peer)))
        theirs = me.known.get(peer, {})
        lacks, wants = me.missing(theirs)
        if pair in self.meetings or not (lacks or wants):
            return
        want = set(me.hold) | {(r, s) for r, steps in theirs.items() for s in steps}
        self.meetings[pair] = (now, want)

    def _check_meetings(self, a, b, now):
        pair = tuple(sorted((a, b)))
        if pair not in self.meetings:
            return
        opened, want = self.meetings[pair]
        if all(want <= self.robots[r].hold.keys() for r in pair):
            del self.meetings[pair]
            self.agreement.append(now - opened)

    def _maps(self):
        return {r: int(me.ctrl.team.counts()[0]) for r, me in self.robots.items()}

    def _union_observed(self):
        seen = np.zeros(self.robots[0].ctrl.team.n_voxels, dtype=bool)
        for me in self.robots.values():
            seen |= me.ctrl.team.full | me.ctrl.team.seen_empty
        return int(seen.sum())


def check_strategy(params):
    """Raise ConfigError unless ``params``' strategy decides on a robot's own map."""
    if params['strategy'] not in PEER_STRATEGIES:
        raise ConfigError('team_mode decentralised decides with '
                          f"{' or '.join(PEER_STRATEGIES)} on each robot's own map, not "
                          f"{params['strategy']} (each robot alone, as uncoordinated: "
                          'radio_range 0)')


def _mean(values):
    return float(np.mean(values)) if values else 0.0


def _disagreement(maps, union):
    """Return the mean share (0-1) of the voxels the team observed that a robot's map lacks."""
    if not union:
        return 0.0
    return float(np.mean([(union - n) / union for n in maps.values()]))
