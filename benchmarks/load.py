#!/usr/bin/env python3
"""Load on one coverage controller (or, --decentralised, on each robot's own), measured
through the real ROS 2 graph.

1. Teams of N robots (default 16 and 32; 8 robots per process) run coordinated_plus episodes
   through the launcher: next_goal latency percentiles from every explorer's request log,
   calls whose response was lost (retried), observations fused against those the cameras sent,
   and where the time of a next_goal goes (the controller's next_goal_timing.csv joined with
   the explorers' logs: transport and executor queueing, wait for the observation, its fusion,
   the lock, the decision). The 1-robot team is always measured in the same run, as the
   baseline.
2. A flood of large observations (default 100,000 points at 10 Hz from each of 4 robots) is
   published into a controller for --flood-seconds: offered against fused rate, the fusion lag
   (receive time - stamp), and the controller's resident memory over time.

``--decentralised`` runs decentralised teams instead (``--radio-range``, default 50 m): each
robot's coverage node in its robots' container (the launcher's --robots-per-process) answers
its own explorer's next_goal, a radio_sim between them. Every team's peak memory (PSS summed
over its processes) is printed, and the issues' targets for the sizes run, as met or not.

``--profile DIR`` also samples the controller and the first robots' process of every team with
py-spy (``pip install py-spy``, ``--gil``: the thread holding the GIL) and prints where their
Python time went. Every team's CPU time (user + system, by kind of process) is measured too:
how many of the machine's cores the whole team kept busy. ``--controller-cpus LIST`` runs every
team with the launcher's option of that name (the controller on those CPUs, the rest of the
graph on the others).

    .venv/bin/python benchmarks/load.py [--robots 1 16 32] [--flood-seconds 20] [--json out]
        [--max-travel 100] [--domain-id D] [--profile DIR] [--controller-cpus LIST]
        [--decentralised [--radio-range M]]
"""

import argparse
import collections
import csv
import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from viscover_ros.launch.description import ros_env  # noqa: E402
from viscover_ros.ros.request_timing import TIMING_FILE  # noqa: E402

PIAZZA = ROOT / 'maps' / 'piazza'
FLOOD_DOMAIN_OFFSET = 50  # the flood runs in --domain-id + this
MAX_DOMAIN = 232  # the largest ROS_DOMAIN_ID Fast DDS takes
TEXT_COLUMNS = ('service',)  # next_goal_timing.csv's columns that are not numbers
PHASES = ('transport_s', 'wait_arrival_s', 'fusion_s', 'wake_s', 'lock_s', 'decision_s')
# transport_s split at the controller's callback (the request's stamp is its send time)
TRANSPORT_PARTS = ('inbound_s', 'sender_s', 'delivery_s', 'queue_s', 'outbound_s')
PHASE_NAMES = {'transport_s': 'transport + executor queue',
               'inbound_s': '  request to the callback',
               'sender_s': "    in the explorer's process",
               'delivery_s': '    DDS delivery', 'queue_s': "    in the controller's queue",
               'outbound_s': '  answer to the explorer', 'wait_arrival_s':
               'wait for the observation', 'fusion_s': 'its fusion', 'wake_s': 'wake-up',
               'lock_s': 'lock (other work)', 'decision_s': 'decision'}
# py-spy frames that say what a sample was doing, checked in order on each stack (innermost
# match of the first bucket that matches wins); the rest is the executor or other Python
PROFILE_BUCKETS = (
    ('decision: whole-map field or windows', ('_whole_map_pays (',)),
    ('decision: reward fields (FFT)', ('fields (viscover_ros/core/reward.py',
                                       'viscover_ros/core/fields.py')),
    ('decision: gain and reservations', ('gain_for (viscover_ros/core/controller.py',
                                         '_planning_gain (viscover_ros/core/controller.py',
                                         'voxels_in_view (')),
    ('decision: candidates, costs, argmax', ('decide (viscover_ros/core/planner.py',
                                             'next_goal (viscover_ros/core/controller.py')),
    ('fusion: descriptor and map (core)', ('observe (viscover_ros/core/controller.py',)),
    ('peers: codec, summaries, syncs (not fusion)', ('viscover_ros/core/peer_codec.py',
                                                    'viscover_ros/core/peers.py',
                                                    'viscover_ros/ros/peer_link.py')),
    ('checkpoint', ('viscover_ros/ros/controller_durability.py',)),
    ('observation: conversion and checks', ('_fuse (viscover_ros/ros/nodes/coverage_controller',
                                            'observation_callback (',
                                            'viscover_ros/core/intake.py')),
    ('stats and run files', ('stats_callback (', 'viscover_ros/ros/controller_outputs.py')),
    ('next_goal callback (other)', ('next_goal_callback (',)),
    ('liveness, graph queries', ('liveness_callback (',)),
    ('simulator: motion and publishing', ('diffdrive_sim.py',)),
    ('explorer loop', ('explorer.py',)),
    ('camera: visibility', ('camera_sim.py',)),
    ('rclpy executor (waiting set, dispatch, tasks)', ('rclpy/executors.py',
                                                       '_worker (concurrent/futures/thread.py')),
)


# the processes of the simulated world (CpuMeter's kinds): robots' containers or nodes, camera
SIMULATED_WORLD = ('container', 'diffdrive_sim', 'explorer', 'camera_sim')
# (robots, decentralised, key, limit, what): the issues' targets on this 2-core machine
TARGETS = ((16, False, 'p95_ms', 40.0, 'next_goal p95 < 40 ms'),
           (64, False, 'p95_ms', 100.0, 'next_goal p95 < 100 ms'),
           (64, False, 'world_cpu_ms_per_goal', 4.0, "the simulated world's CPU per goal <= 4 ms"),
           (64, True, 'p95_ms', 20.0, 'next_goal answered locally: p95 < 20 ms'))


def print_targets(teams):
    """Print each target that a measured team size has, as met or not, beside its figure."""
    for t in teams:
        for robots, decentralised, key, limit, what in TARGETS:
            if t['robots'] != robots or t['decentralised'] != decentralised or key not in t:
                continue
            ok = t[key] <= limit and t['responses_lost'] == 0 and t['exit'] == 0
            print(f'target, {robots} robots' + (' (decentralised)' if decentralised else '')
                  + f': {what}, none lost: {t[key]:.1f}, {t["responses_lost"]} lost, exit '
                  f'{t["exit"]}: ' + ('met' if ok else 'NOT met'))


def steal_s():
    """Return the CPU time [s] the host has taken from this machine's CPUs since boot (the
    steal column of /proc/stat: a virtual machine's CPUs run other guests meanwhile), or None
    where there is no such figure. A team measured while the host took much of it was
    measured on fewer cores than it seems."""
    try:
        with open('/proc/stat') as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def percentile(values, q):
    return float(np.percentile(values, q)) if len(values) else float('nan')


def team(robots, domain, rate, max_travel, workdir, profile=None, per_process=8,
         controller_cpus=None, radio_range=None):
    """Run one team; return its figures (profile: a folder for py-spy samples, or None;
    radio_range: [m] a decentralised team with this radio (0: each robot alone), None:
    central)."""
    run = Path(workdir) / f'team_{robots}'
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--robots', str(robots), '--strategy', 'coordinated_plus', '--seed', '0',
            '--domain-id', str(domain), '--rate', str(rate), '--out', str(run),
            '--robots-per-process', str(min(per_process, robots)),
            '--set', f'max_travel={max_travel}', '--startup-timeout',
            # a decentralised team brings up twice the managed nodes, its robots' own
            # controllers one by one while the first robots' peer traffic already runs
            '180' if radio_range is None else '900']
    if controller_cpus:
        argv += ['--controller-cpus', controller_cpus]
    if radio_range is not None:  # each robot's coverage node in its robots' container
        argv += ['--decentralised', '--set', f'radio_range={radio_range}']
    t0 = time.perf_counter()
    stolen0 = steal_s()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    cpu = CpuMeter(proc.pid)
    try:
        spies = start_profilers(proc, robots, profile, radio_range is None) if profile else []
        proc.communicate(timeout=1800)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    wall = time.perf_counter() - t0
    stolen1 = steal_s()
    cpu_s = cpu.stop()
    for spy in spies:
        spy['proc'].wait(timeout=120)
    calls = []  # (robot, end wall time [s], latency [s], answered)
    for r in range(robots):
        path = run / 'logs' / f'robot_{r}_requests.csv'
        if not path.exists():
            continue
        with open(path, newline='') as f:
            for row in csv.DictReader(f):
                calls.append((r, float(row['wall_time_s']), float(row['latency_s']),
                              row['answered'] == 'True'))
    latencies = [1e3 * c[2] for c in calls if c[3]]
    lost = sum(1 for c in calls if not c[3])
    if radio_range is None:
        metrics = read_json(run / 'metrics.json')
        fused, dropped = metrics.get('observations'), metrics.get('observations_dropped')
        timing = [run / TIMING_FILE]
    else:  # each robot's node fuses its own views (and its peers')
        per = [read_json(run / f'robot_{r}' / 'metrics.json') for r in range(robots)]
        own = [next((e for e in m.get('per_robot', []) if e['robot'] == r), {})
               for r, m in enumerate(per)]
        fused = sum(e.get('observations', 0) for e in own)
        dropped = collections.Counter()
        for m in per:
            dropped.update(m.get('observations_dropped') or {})
        metrics = {'observations_missed': sum(m.get('observations_missed') or 0 for m in per)}
        timing = [run / f'robot_{r}' / TIMING_FILE for r in range(robots)]
    out = {'robots': robots, 'exit': proc.returncode, 'wall_s': wall, 'calls': len(calls),
           'responses_lost': lost, 'p50_ms': percentile(latencies, 50),
           'p95_ms': percentile(latencies, 95), 'p99_ms': percentile(latencies, 99),
           'max_ms': max(latencies) if latencies else float('nan'),
           'observations_sent': observations_sent(run),
           'observations_fused': fused,
           'observations_dropped': sum((dropped or {}).values()),
           'observations_dropped_by_reason': dict(dropped or {}),
           'observations_missed': metrics.get('observations_missed'),
           'breakdown': breakdown(calls, timing),
           'cpu_s': cpu_s, 'cores_busy': sum(cpu_s.values()) / wall,
           'main_threads': cpu.main_threads(), 'peak_pss_mb': cpu.peak_pss_mb,
           'decentralised': radio_range is not None,
           'host_steal_s': None if None in (stolen0, stolen1) else stolen1 - stolen0,
           'profiled': bool(spies)}
    if spies:
        out['profile'] = {s['what']: summarise_profile(s['path']) for s in spies}
    return out


def read_json(path):
    """Return a JSON file's object ({} when it was not written)."""
    return json.loads(path.read_text()) if path.exists() else {}


class CpuMeter:
    """The CPU time (user + system) of a launcher and its descendants, by kind of process.

    Polled every 0.5 s from a thread (a process's time is read while it lives: a process that
    ends between two polls loses at most its last 0.5 s). Kinds: the node module's last name
    (coverage_controller, camera_sim, container, explorer, diffdrive_sim, recorder, ...) or
    'launcher'.

    Also, from each process's main thread (the one that runs its executor, so its callbacks):
    the time it ran and the time it waited for a CPU while runnable (Linux's
    /proc/PID/task/PID/schedstat), by kind: a node on a busy machine whose requests queue
    may be waiting for the CPU rather than working.

    And the team's peak memory: the largest sum, over one poll, of every process's
    proportional set size (PSS, /proc/PID/smaps_rollup: shared pages split between the
    processes that share them, so the sum is what the team holds), in MiB.
    """

    def __init__(self, pid):
        import threading

        self.root = psutil.Process(pid)
        self.seen = {}  # pid -> (kind, CPU seconds)
        self.sched = {}  # pid -> (kind, main thread's run seconds, its run-queue wait seconds)
        self.peak_pss_mb = 0.0
        self._pss_kb = 0  # this poll's sum
        self.quit = threading.Event()
        self.thread = threading.Thread(target=self._poll, daemon=True)
        self.thread.start()

    def _read(self, p, kind=None):
        try:
            t = p.cpu_times()
            if kind is None:
                cmd = p.cmdline()
                mod = next((a for a in cmd if a.startswith('viscover_ros.ros.nodes.')
                            or a == 'viscover_ros.ros.container'), '')
                kind = mod.rsplit('.', 1)[-1] or 'other'
        except psutil.Error:
            return
        self.seen[p.pid] = (kind, t.user + t.system)
        try:
            with open(f'/proc/{p.pid}/smaps_rollup') as f:
                self._pss_kb += next((int(line.split()[1]) for line in f
                                      if line.startswith('Pss:')), 0)
        except (OSError, ValueError):
            pass
        try:
            with open(f'/proc/{p.pid}/task/{p.pid}/schedstat') as f:
                ran, waited = (int(v) * 1e-9 for v in f.read().split()[:2])
            self.sched[p.pid] = (kind, ran, waited)
        except (OSError, ValueError):
            pass

    def _poll(self):
        while not self.quit.wait(0.5):
            self._pss_kb = 0
            self._read(self.root, 'launcher')
            try:
                kids = self.root.children(recursive=True)
            except psutil.Error:
                return
            for k in kids:
                # 'other' is read again: a child between fork and exec still shows the
                # launcher's command line (its pre-exec CPU pinning widened that window)
                kind = self.seen.get(k.pid, (None,))[0]
                self._read(k, None if kind == 'other' else kind)
            self.peak_pss_mb = max(self.peak_pss_mb, self._pss_kb / 1024)

    def stop(self):
        """Stop polling; return {kind: CPU seconds}."""
        self.quit.set()
        self.thread.join()
        out = collections.Counter()
        for kind, sec in self.seen.values():
            out[kind] += sec
        return dict(out.most_common())

    def main_threads(self):
        """Return {kind: {'ran_s', 'waited_s'}}: the main threads' time on a CPU and waiting
        for one (summed over the processes of a kind), once stopped."""
        out = {}
        for kind, ran, waited in self.sched.values():
            o = out.setdefault(kind, {'ran_s': 0.0, 'waited_s': 0.0})
            o['ran_s'] += ran
            o['waited_s'] += waited
        return out


def observations_sent(run):
    """Return how many observations the explorers say the cameras sent (their last state):
    from the explorers' logs only (the controller's log repeats each stop)."""
    sent = 0
    logs = list((run / 'logs').glob('robots_*.log')) + list(
        (run / 'logs').glob('robot_*_explorer.log'))
    for log in logs:
        # 'robot 3: stopped: ...' is the explorer's; 'robot 3 stopped: ...' the controller's
        # (in one container's log beside it when a decentralised robot's node is there)
        sent += sum(int(n) for n in re.findall(r'robot \d+: stopped: [^;]*; observations (\d+)',
                                               log.read_text(errors='replace')))
    return sent


def breakdown(calls, timing_csvs):
    """Return where the time of the answered next_goal calls went: per phase, ms percentiles.

    timing_csvs: the controller's next_goal_timing.csv, or a list of them (a decentralised
    team's, one per robot).

    Each explorer call (robot, end, latency) is matched with the controller's timing row of the
    same robot received within the call; transport_s is the latency minus the controller's
    server time (the request and response in DDS, and the wait for an executor thread).
    """
    if isinstance(timing_csvs, (str, Path)):
        timing_csvs = [timing_csvs]
    rows = collections.defaultdict(list)
    for timing_csv in timing_csvs:
        if not timing_csv.exists():
            continue
        with open(timing_csv, newline='') as f:
            for row in csv.DictReader(f):
                rows[int(row['robot'])].append({k: v if k in TEXT_COLUMNS else float(v)
                                                for k, v in row.items()})
    if not rows:
        return None
    joined = []
    for robot, end, latency, answered in calls:
        if not answered:
            continue
        start = end - latency
        inside = [t for t in rows[robot] if start - 0.01 <= t['received_wall_s'] <= end + 0.01]
        if not inside:
            continue
        t = inside[-1]  # the last one the call saw (a retried request re-sends it)
        transport = max(0.0, latency - t['server_s'])
        inbound = min(t.get('inbound_s', float('nan')), transport)  # nan: not known
        # inbound split at DDS's source and received timestamps (nan: rmw did not say)
        sender, queue = t.get('sender_s', float('nan')), t.get('queue_s', float('nan'))
        joined.append(dict(t, latency_s=latency, transport_s=transport, inbound_s=inbound,
                           outbound_s=transport - inbound,
                           delivery_s=max(0.0, inbound - sender - queue)
                           if np.isfinite(inbound + sender + queue) else float('nan')))
    if not joined:
        return None
    out = {'matched': len(joined),
           'waited_share': sum(j['waited'] for j in joined) / len(joined),
           'own_service_share': sum(j.get('service') == 'own' for j in joined) / len(joined)}
    total = sum(j['latency_s'] for j in joined)
    for key in PHASES + TRANSPORT_PARTS + ('server_s', 'latency_s'):
        v = np.array([j[key] for j in joined]) * 1e3
        v = v[np.isfinite(v)]  # the parts of transport: only where the send time is known
        if not len(v):
            continue
        out[key] = {'mean_ms': float(v.mean()), 'p50_ms': float(np.percentile(v, 50)),
                    'p95_ms': float(np.percentile(v, 95)),
                    'share': float(v.sum() / 1e3 / total) if total > 0 else float('nan')}
    return out


def print_breakdown(n, b):
    if not b:
        print(f'  {n} robots: no timing rows matched (controller without {TIMING_FILE}?)')
        return
    print(f'  {n} robots: where the time of a next_goal goes ({b["matched"]} calls, '
          f'{100 * b["waited_share"]:.0f} % waited for an observation, '
          f'{100 * b["own_service_share"]:.0f} % through the robot\'s own service)')
    print(f'    {"phase":<30} {"mean ms":>8} {"p50 ms":>8} {"p95 ms":>8} {"share":>6}')
    for key in PHASES[:1] + TRANSPORT_PARTS + PHASES[1:] + ('latency_s',):
        if key not in b:
            continue
        name = PHASE_NAMES.get(key, 'latency (explorer)')
        v = b[key]
        print(f'    {name:<30} {v["mean_ms"]:8.1f} {v["p50_ms"]:8.1f} {v["p95_ms"]:8.1f} '
              f'{100 * v["share"]:5.1f}%')


def start_profilers(launch, robots, folder, central=True):
    """Attach py-spy to the controller (``central``: a decentralised team has none) and the
    first robots' process of a launch; return them.

    Waits (up to 120 s) for the launcher to start them. Samples are written as py-spy's raw
    (collapsed) stacks, ``folder/team_<N>_<what>.txt``.
    """
    import psutil

    spy = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    wanted = {'controller': 'viscover_ros.ros.nodes.coverage_controller',
              'robots': 'viscover_ros.ros.container' if robots > 1
              else 'viscover_ros.ros.nodes.explorer'}
    if not central:
        wanted.pop('controller')
    found = {}
    deadline = time.monotonic() + 120
    parent = psutil.Process(launch.pid)
    while len(found) < len(wanted) and time.monotonic() < deadline and launch.poll() is None:
        try:
            kids = parent.children(recursive=True)
        except psutil.NoSuchProcess:
            break
        for k in kids:
            try:
                cmd = ' '.join(k.cmdline())
            except psutil.Error:
                continue
            for what, module in wanted.items():
                if what not in found and module in cmd:
                    found[what] = k.pid
        time.sleep(0.2)
    spies = []
    for what, pid in found.items():
        path = folder / f'team_{robots}_{what}.txt'
        # --gil: the thread holding the GIL (Python's CPU); without it py-spy counted threads
        # blocked in Condition.wait (the explorers' loops) as busy
        p = subprocess.Popen([spy, 'record', '--pid', str(pid), '--rate', '50', '--nonblocking',
                              '--gil', '--format', 'raw', '--output', str(path)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        spies.append({'what': what, 'pid': pid, 'path': path, 'proc': p})
    return spies


def summarise_profile(path):
    """Return {bucket: share of samples} of a py-spy raw profile (see PROFILE_BUCKETS)."""
    counts = collections.Counter()
    if not Path(path).exists():
        return {}
    for line in Path(path).read_text(errors='replace').splitlines():
        stack, _, n = line.rpartition(' ')
        if not n.isdigit():
            continue
        bucket = 'other Python' if stack.strip() else 'threads with no Python frame (native)'
        for name, needles in PROFILE_BUCKETS:
            if any(x in stack for x in needles):
                bucket = name
                break
        counts[bucket] += int(n)
    total = sum(counts.values())
    return {'samples': total, **{k: v / total for k, v in counts.most_common()}} if total \
        else {}


def print_profile(n, prof):
    for what, shares in prof.items():
        if not shares:
            continue
        print(f'  {n} robots, {what} process: {shares["samples"]} samples at 50 Hz '
              f'(CPU time only)')
        for k, v in shares.items():
            if k != 'samples':
                print(f'    {100 * v:5.1f}%  {k}')


def flood(domain, seconds, robots, points, hz, workdir, window=None):
    """Publish large observations into a controller through an ObservationSender (window:
    its observation_window, None for the default); return offered/fused rates and memory."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from viscover_interfaces.msg import CoverageStats, Observation
    from viscover_ros.core import params as P
    from viscover_ros.ros import convert
    from viscover_ros.ros.observation_sender import ObservationSender
    from viscover_ros.scene.model import Scene

    run = Path(workdir) / 'flood'
    run.mkdir()
    from viscover_ros.ros.signing import TeamSigning
    from viscover_ros.util import keys

    keys.write_team(run / 'keys')  # the flood signs as the team's camera does
    team_key = run / 'keys' / keys.TEAM_FILE
    values = P.resolve(overrides={'scene': str(PIAZZA), 'robots': robots, 'run_dir': str(run),
                                  'key_file': str(team_key),
                                  'checkpoint': str(run / 'checkpoint.npz'),
                                  'checkpoint_every': 10, 'stats_period': 0.5,
                                  **({'observation_window': window} if window else {})})
    (run / 'params.yaml').write_text(P.render_yaml(values))
    env = ros_env(domain)
    log = open(run / 'controller.log', 'wb')
    ctl = subprocess.Popen([sys.executable, '-m', 'viscover_ros.ros.nodes.coverage_controller',
                            '--ros-args', '--params-file', str(run / 'params.yaml')], env=env,
                           stdout=log, stderr=subprocess.STDOUT)
    proc = psutil.Process(ctl.pid)
    scene = Scene.load(PIAZZA)
    rng = np.random.default_rng(0)
    lo = scene.grid.origin_array + 0.01
    hi = lo + scene.grid.extent - 0.02
    xyz = rng.uniform(lo, hi, (points, 3))  # index -1: used as sent, like a real robot's
    os.environ.update(env)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('flood', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stats = []
    node.create_subscription(CoverageStats, '/coverage/stats', stats.append, 50)
    sender = ObservationSender(node, '/observations', values['observation_window'],
                               values['observation_resend'], values['observation_history'],
                               signing=TeamSigning(keys.load(team_key)))
    pub = sender.pub
    template = convert.points_cloud(xyz, np.full(points, -1), 'map',
                                    node.get_clock().now().to_msg())
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    rss, sent, offered, held_back, pending_max = [], 0, 0, 0, 0
    steps = [0] * robots
    period = 1.0 / hz
    t0 = time.monotonic()
    nxt = t0
    while time.monotonic() - t0 < seconds:
        for r in range(robots):
            offered += 1
            if not sender.has_room(r):  # back-pressure: this view waits for the next period
                held_back += 1
                continue
            msg = Observation()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'map'
            msg.robot_id = r
            msg.step = steps[r]
            steps[r] += 1
            yaw = float(rng.uniform(-np.pi, np.pi))
            msg.camera_pose = convert.pose_msg(0.0, 0.0, yaw)
            template.header.stamp = msg.header.stamp
            msg.points = template
            sender.send(msg)
            sent += 1
        pending_max = max(pending_max, sender.pending())
        nxt += period
        while time.monotonic() < nxt:
            ex.spin_once(timeout_sec=max(0.0, nxt - time.monotonic()))
        rss.append((time.monotonic() - t0, proc.memory_info().rss / 2**20))
    # every view acknowledged (held: fused, or dropped for a reason), then the next stats after
    # that (the acknowledgements follow the checkpoint, which follows the fusions)
    end = time.monotonic() + 60
    while time.monotonic() < end and sender.pending():
        ex.spin_once(timeout_sec=0.2)
        rss.append((time.monotonic() - t0, proc.memory_info().rss / 2**20))
    seen = len(stats)
    while time.monotonic() < end and len(stats) < seen + 2:
        ex.spin_once(timeout_sec=0.2)
    drain = time.monotonic() - t0 - seconds
    last = stats[-1] if stats else None
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    ctl.send_signal(2)
    ctl.wait(30)
    mem = np.array([m for _, m in rss])
    half = len(mem) // 2
    return {'offered_obs_per_s': robots * hz, 'points_per_obs': points,
            'offered_points_per_s': robots * hz * points, 'offered': offered,
            'held_back': held_back, 'published': sent, 'resent': sender.resent(),
            'unacknowledged_max': pending_max, 'unacknowledged_end': sender.pending(),
            'window': values['observation_window'],
            'fused': last.observations_fused if last else 0,
            'dropped': last.observations_dropped if last else 0,
            'missed_reported': last.observations_missed if last else 0,
            'fused_points_per_s_median': float(np.median([s.fused_points_per_s for s in stats
                                                          if s.fused_points_per_s > 0]))
            if stats else 0.0,
            'lag_max_s': max(s.fusion_lag_max_s for s in stats) if stats else float('nan'),
            'drain_after_publishing_s': drain,
            'rss_mb_first_half_max': float(mem[:half].max()) if half else float('nan'),
            'rss_mb_second_half_max': float(mem[half:].max()) if half else float('nan')}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', type=int, nargs='+', default=[1, 16, 32],
                    help='team sizes (the 1-robot baseline is always run first)')
    ap.add_argument('--rate', type=float, default=20.0, help='sim_rate of the teams')
    ap.add_argument('--max-travel', type=float, default=25.0)
    ap.add_argument('--flood-seconds', type=float, default=20.0, help='0 skips the flood')
    ap.add_argument('--flood-points', type=int, default=100_000)
    ap.add_argument('--flood-hz', type=float, default=10.0)
    ap.add_argument('--flood-robots', type=int, default=4)
    ap.add_argument('--domain-id', type=int, default=90)
    ap.add_argument('--robots-per-process', type=int, default=8,
                    help="robots (simulator and explorer) in one process (the launcher's option)")
    ap.add_argument('--controller-cpus', metavar='LIST',
                    help="the launcher's option: the controller on these CPUs, the rest of "
                         "each team's graph on the others")
    ap.add_argument('--profile', metavar='DIR', help='py-spy the controller and a robots '
                    'process of each team; raw stacks in DIR')
    ap.add_argument('--decentralised', action='store_true',
                    help="decentralised teams: each robot's coverage node in its robots' "
                         'container, answering its own next_goal, a radio_sim between them')
    ap.add_argument('--radio-range', type=float, default=50.0, metavar='M',
                    help="[m] the decentralised teams' radio_range (0: each robot alone; "
                         'default 50)')
    ap.add_argument('--json', help='write the figures here')
    args = ap.parse_args(argv)
    radio = args.radio_range if args.decentralised else None
    sizes = [1] + [n for n in args.robots if n != 1]
    # the teams use domains D, D+1, ..., the flood D+50; Fast DDS takes 0 to 232
    top = args.domain_id + (FLOOD_DOMAIN_OFFSET if args.flood_seconds > 0 else len(sizes) - 1)
    if args.domain_id < 0 or top > MAX_DOMAIN:
        ap.error(f'--domain-id {args.domain_id}: the runs would use domains up to {top}, '
                 f'above {MAX_DOMAIN} (Fast DDS computes its ports from it)')
    out = {'teams': [], 'flood': None, 'max_travel': args.max_travel, 'sim_rate': args.rate,
           'robots_per_process': args.robots_per_process,
           'controller_cpus': args.controller_cpus, 'radio_range': radio,
           'cpus': os.cpu_count(), 'load_average_start': os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix='viscover_load_') as work:
        head = (f'{"robots":>6} {"wall s":>7} {"calls":>6} {"lost":>5} {"p50 ms":>7} '
                f'{"p95 ms":>7} {"p99 ms":>7} {"max ms":>7} {"sent":>6} {"fused":>6} '
                f'{"dropped":>7} exit')
        if args.controller_cpus:
            print(f'the controller on CPUs {args.controller_cpus}, the rest of each team on the '
                  f'others (--controller-cpus)')
        print(head)
        for k, n in enumerate(sizes):
            t = team(n, args.domain_id + k, args.rate, args.max_travel, work, args.profile,
                     args.robots_per_process, args.controller_cpus, radio)
            out['teams'].append(t)
            print(f'{n:>6} {t["wall_s"]:7.1f} {t["calls"]:6d} {t["responses_lost"]:5d} '
                  f'{t["p50_ms"]:7.1f} {t["p95_ms"]:7.1f} {t["p99_ms"]:7.1f} {t["max_ms"]:7.1f} '
                  f'{t["observations_sent"]:>6} {t["observations_fused"]!s:>6} '
                  f'{t["observations_dropped"]:7d} {t["exit"]}' + ('  (baseline)' if n == 1
                                                                    else ''), flush=True)
        for t in out['teams']:
            print(f'  {t["robots"]} robots: CPU {sum(t["cpu_s"].values()):.0f} s in '
                  f'{t["wall_s"]:.0f} s = {t["cores_busy"]:.2f} of {os.cpu_count()} cores busy ('
                  + ', '.join(f'{k} {v:.0f} s' for k, v in t['cpu_s'].items()) + ')')
            if t.get('host_steal_s') is not None:
                print(f'  {t["robots"]} robots: the host took {t["host_steal_s"]:.0f} s of CPU '
                      f'({t["host_steal_s"] / t["wall_s"]:.2f} of a core on average; '
                      f'steal in /proc/stat)' + ('; py-spy sampled the team: its latencies '
                                                 'are not figures to quote' if t['profiled']
                                                 else ''))
            main = t.get('main_threads') or {}
            if main:
                print(f'  {t["robots"]} robots: main threads on a CPU / waiting for one: '
                      + ', '.join(f'{k} {v["ran_s"]:.0f} / {v["waited_s"]:.0f} s'
                                  for k, v in sorted(main.items(),
                                                     key=lambda kv: -kv[1]['ran_s'])))
            sim = sum(v for k, v in t['cpu_s'].items() if k in SIMULATED_WORLD)
            if not t['decentralised'] and t['calls']:  # (there, containers hold coverage too)
                t['world_cpu_ms_per_goal'] = 1e3 * sim / t['calls']
                print(f'  {t["robots"]} robots: the simulated world\'s CPU per goal '
                      f'{t["world_cpu_ms_per_goal"]:.1f} ms ({sim:.0f} s over {t["calls"]} '
                      f'goals: ' + ', '.join(k for k in SIMULATED_WORLD if k in t['cpu_s'])
                      + ')')
            print(f'  {t["robots"]} robots: peak memory {t["peak_pss_mb"]:.0f} MiB (PSS summed '
                  f'over every process of the team)')
            print_breakdown(t['robots'], t['breakdown'])
            if t.get('profile'):
                print_profile(t['robots'], t['profile'])
        print_targets(out['teams'])
        if args.flood_seconds > 0:
            f = flood(args.domain_id + FLOOD_DOMAIN_OFFSET, args.flood_seconds, args.flood_robots,
                      args.flood_points, args.flood_hz, work)
            out['flood'] = f
            print(f'flood: offered {f["offered_obs_per_s"]:.0f} obs/s x {f["points_per_obs"]} '
                  f'points = {f["offered_points_per_s"] / 1e6:.1f} M points/s ({f["offered"]} '
                  f'views, {f["held_back"]} held back by the window of {f["window"]} per '
                  f'robot); published {f["published"]} (resent {f["resent"]}, at most '
                  f'{f["unacknowledged_max"]} unacknowledged, {f["unacknowledged_end"]} at the '
                  f'end), fused {f["fused"]}, dropped {f["dropped"]}, reported '
                  f'missed (never received) {f["missed_reported"]}; fused '
                  f'{f["fused_points_per_s_median"] / 1e6:.2f} M points/s (median); max lag '
                  f'{f["lag_max_s"]:.2f} s; drained {f["drain_after_publishing_s"]:.1f} s after '
                  f'publishing stopped; controller RSS max {f["rss_mb_first_half_max"]:.0f} MB '
                  f'(first half) / {f["rss_mb_second_half_max"]:.0f} MB (second half)')
    out['load_average_end'] = os.getloadavg()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
