#!/usr/bin/env python3
"""What signing costs per message: a view of N points, a next_goal request and its answer.

Each message is built as the nodes build it (ros/convert.py), then signed by its sender and
checked by its receiver (ros/signing.py: HMAC-SHA-256 over the canonical encoding of its
fields). Printed side by side with the baseline of the same run, rclpy's serialize_message of
the same message (what DDS does to it anyway, once per publish): the median over --repeat
calls of each, in milliseconds.

    .venv/bin/python benchmarks/signing.py [--points 1000 10000 100000] [--repeat 200]
"""

import argparse
import statistics
import time

import numpy as np
from rclpy.serialization import serialize_message

from viscover_interfaces.msg import Observation
from viscover_interfaces.srv import NextGoal
from viscover_ros.ros import convert
from viscover_ros.ros.signing import mac_of, TeamSigning
from viscover_ros.util import keys


def median_ms(fn, repeat):
    """Return the median wall time [ms] of ``repeat`` calls of fn()."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def view(points, rng):
    msg = Observation(robot_id=1, step=7, distance_m=12.5, turning_rad=3.0)
    msg.header.frame_id = 'map'
    msg.camera_pose = convert.pose_msg(1.0, 2.0, 0.3)
    msg.points = convert.points_cloud(rng.uniform(-50, 50, (points, 3)), np.arange(points),
                                      'map', msg.header.stamp)
    return msg


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--points', type=int, nargs='+', default=[1000, 10_000, 100_000])
    ap.add_argument('--repeat', type=int, default=200)
    args = ap.parse_args(argv)
    team = keys.Keyring('team', keys.new_team_key())
    sender, receiver = TeamSigning(team), TeamSigning(team, window=1e12)
    receiver.verifier.check = _no_replay(receiver.verifier.check)
    rng = np.random.default_rng(0)
    rows = []
    for n in args.points:
        msg = view(n, rng)
        sender.sign(msg, 1)
        rows.append((f'Observation, {n:,} points ({len(msg.points.data) / 1e6:.2f} MB)',
                     median_ms(lambda m=msg: serialize_message(m), args.repeat),
                     median_ms(lambda m=msg: sender.sign(m, 1), args.repeat),
                     median_ms(lambda m=msg: receiver.check(m, 'observation', 1),
                               args.repeat)))
    req = NextGoal.Request(robot_id=1, observations_sent=7)
    req.pose = convert.pose_stamped(1.0, 2.0, 0.3, 'map', view(1, rng).header.stamp)
    sender.sign(req, 1)
    rows.append(('NextGoal request', median_ms(lambda: serialize_message(req), args.repeat),
                 median_ms(lambda: sender.sign(req, 1), args.repeat),
                 median_ms(lambda: receiver.check(req, 'next_goal', 1), args.repeat)))
    resp = NextGoal.Response(success=True, message='ok', utility=1.0, candidates=9)
    resp.goal = req.pose
    sender.sign(resp, 1, mac_of(req))
    rows.append(('NextGoal answer', median_ms(lambda: serialize_message(resp), args.repeat),
                 median_ms(lambda: sender.sign(resp, 1, mac_of(req)), args.repeat),
                 median_ms(lambda: receiver.check(resp, 'answer', 1, mac_of(req)),
                           args.repeat)))
    print('| message | serialize_message (baseline) | sign | check |')
    print('|---|---|---|---|')
    for name, base, sign, check in rows:
        print(f'| {name} | {base:.3f} ms | {sign:.3f} ms | {check:.3f} ms |')
    return 0


def _no_replay(check):
    """The same message is checked again and again here: take each as new (the HMAC and the
    encoding are what is timed, not the replay rule's dictionary lookup)."""
    def fresh(stream, robot, timestamp, signature, data):
        why = check(stream, robot, timestamp, signature, data)
        return None if why == 'replayed' else why
    return fresh


if __name__ == '__main__':
    raise SystemExit(main())
