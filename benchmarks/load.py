#!/usr/bin/env python3
"""Load on one coverage controller, measured through the real ROS 2 graph.

1. Teams of N robots (default 16 and 32; 8 robots per process) run coordinated_plus episodes
   through the launcher: next_goal latency percentiles from every explorer's request log,
   calls whose response was lost (retried), observations fused against those the cameras sent.
   The 1-robot team is measured in the same run as the baseline.
2. A flood of large observations (default 100,000 points at 10 Hz from each of 4 robots) is
   published into a controller for --flood-seconds: offered against fused rate, the fusion lag
   (receive time - stamp), and the controller's resident memory over time.

    .venv/bin/python benchmarks/load.py [--robots 1 16 32] [--flood-seconds 20] [--json out]
"""

import argparse
import csv
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from viscover_ros.launcher import ros_env  # noqa: E402

PIAZZA = ROOT / 'maps' / 'piazza'


def percentile(values, q):
    return float(np.percentile(values, q)) if len(values) else float('nan')


def team(robots, domain, rate, max_travel, workdir):
    """Run one team; return its figures."""
    run = Path(workdir) / f'team_{robots}'
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--robots', str(robots), '--strategy', 'coordinated_plus', '--seed', '0',
            '--domain-id', str(domain), '--rate', str(rate), '--out', str(run),
            '--robots-per-process', str(min(8, robots)), '--set', f'max_travel={max_travel}',
            '--startup-timeout', '180']
    t0 = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    latencies, lost, calls = [], 0, 0
    for r in range(robots):
        path = run / 'logs' / f'robot_{r}_requests.csv'
        if not path.exists():
            continue
        with open(path, newline='') as f:
            for row in csv.DictReader(f):
                calls += 1
                if row['answered'] == 'True':
                    latencies.append(1e3 * float(row['latency_s']))
                else:
                    lost += 1
    metrics = json.loads((run / 'metrics.json').read_text()) if (run / 'metrics.json').exists() \
        else {}
    return {'robots': robots, 'exit': done.returncode, 'wall_s': wall, 'calls': calls,
            'responses_lost': lost, 'p50_ms': percentile(latencies, 50),
            'p95_ms': percentile(latencies, 95), 'p99_ms': percentile(latencies, 99),
            'max_ms': max(latencies) if latencies else float('nan'),
            'observations_fused': metrics.get('observations'),
            'observations_dropped': sum((metrics.get('observations_dropped') or {}).values())}


def flood(domain, seconds, robots, points, hz, workdir):
    """Publish large observations into a controller; return offered/fused rates and memory."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from viscover_interfaces.msg import CoverageStats, Observation

    from viscover_ros import convert
    from viscover_ros.core import params as P
    from viscover_ros.core.scene import Scene
    from viscover_ros.nodes.common import observations_qos

    run = Path(workdir) / 'flood'
    run.mkdir()
    values = P.resolve(overrides={'scene': str(PIAZZA), 'robots': robots, 'run_dir': str(run),
                                  'checkpoint': str(run / 'checkpoint.npz'),
                                  'checkpoint_every': 10, 'stats_period': 0.5})
    (run / 'params.yaml').write_text(P.render_yaml(values))
    env = ros_env(domain)
    log = open(run / 'controller.log', 'wb')
    ctl = subprocess.Popen([sys.executable, '-m', 'viscover_ros.nodes.coverage_controller',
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
    pub = node.create_publisher(Observation, '/observations', observations_qos(10))
    template = convert.points_cloud(xyz, np.full(points, -1), 'map',
                                    node.get_clock().now().to_msg())
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    rss, sent = [], 0
    period = 1.0 / hz
    t0 = time.monotonic()
    nxt = t0
    while time.monotonic() - t0 < seconds:
        for r in range(robots):
            msg = Observation()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'map'
            msg.robot_id = r
            msg.step = sent // robots
            yaw = float(rng.uniform(-np.pi, np.pi))
            msg.camera_pose = convert.pose_msg(0.0, 0.0, yaw)
            template.header.stamp = msg.header.stamp
            msg.points = template
            pub.publish(msg)
            sent += 1
        nxt += period
        while time.monotonic() < nxt:
            ex.spin_once(timeout_sec=max(0.0, nxt - time.monotonic()))
        rss.append((time.monotonic() - t0, proc.memory_info().rss / 2**20))
    end = time.monotonic() + 60
    while time.monotonic() < end and not (stats and stats[-1].observations_fused
                                          + stats[-1].observations_dropped
                                          + stats[-1].observations_missed >= sent):
        ex.spin_once(timeout_sec=0.2)
        rss.append((time.monotonic() - t0, proc.memory_info().rss / 2**20))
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
            'offered_points_per_s': robots * hz * points, 'published': sent,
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
    ap.add_argument('--robots', type=int, nargs='+', default=[1, 16, 32])
    ap.add_argument('--rate', type=float, default=20.0, help='sim_rate of the teams')
    ap.add_argument('--max-travel', type=float, default=25.0)
    ap.add_argument('--flood-seconds', type=float, default=20.0, help='0 skips the flood')
    ap.add_argument('--flood-points', type=int, default=100_000)
    ap.add_argument('--flood-hz', type=float, default=10.0)
    ap.add_argument('--flood-robots', type=int, default=4)
    ap.add_argument('--domain-id', type=int, default=90)
    ap.add_argument('--json', help='write the figures here')
    args = ap.parse_args(argv)
    out = {'teams': [], 'flood': None}
    with tempfile.TemporaryDirectory(prefix='viscover_load_') as work:
        print(f'{"robots":>6} {"wall s":>7} {"calls":>6} {"lost":>5} {"p50 ms":>7} '
              f'{"p95 ms":>7} {"p99 ms":>7} {"max ms":>7} {"fused":>6} {"dropped":>7} exit')
        for k, n in enumerate(args.robots):
            t = team(n, args.domain_id + k, args.rate, args.max_travel, work)
            out['teams'].append(t)
            print(f'{n:>6} {t["wall_s"]:7.1f} {t["calls"]:6d} {t["responses_lost"]:5d} '
                  f'{t["p50_ms"]:7.1f} {t["p95_ms"]:7.1f} {t["p99_ms"]:7.1f} {t["max_ms"]:7.1f} '
                  f'{t["observations_fused"]!s:>6} {t["observations_dropped"]:7d} {t["exit"]}')
        if args.flood_seconds > 0:
            f = flood(args.domain_id + 50, args.flood_seconds, args.flood_robots,
                      args.flood_points, args.flood_hz, work)
            out['flood'] = f
            print(f'flood: offered {f["offered_obs_per_s"]:.0f} obs/s x {f["points_per_obs"]} '
                  f'points = {f["offered_points_per_s"] / 1e6:.1f} M points/s; published '
                  f'{f["published"]}, fused {f["fused"]}, dropped {f["dropped"]}, reported '
                  f'missed (never received) {f["missed_reported"]}; fused '
                  f'{f["fused_points_per_s_median"] / 1e6:.2f} M points/s (median); max lag '
                  f'{f["lag_max_s"]:.2f} s; drained {f["drain_after_publishing_s"]:.1f} s after '
                  f'publishing stopped; controller RSS max {f["rss_mb_first_half_max"]:.0f} MB '
                  f'(first half) / {f["rss_mb_second_half_max"]:.0f} MB (second half)')
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
