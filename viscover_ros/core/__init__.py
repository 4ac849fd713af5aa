"""The pure core of viscover: every algorithm, on numpy arrays; never imports rclpy."""

import os

# open3d's OpenMP threads sleep rather than spin while they wait (unless the user chose):
# spinning threads made a scene build many times slower on a 2-core machine busy with other
# processes. It must be set before open3d (libgomp) loads, hence here.
os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
