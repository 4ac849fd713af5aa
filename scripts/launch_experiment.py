#!/usr/bin/env python3
"""Start the viscover ROS 2 graph: the same as `viscover launch` (ROS 2 launch has no wheel).

    scripts/launch_experiment.py --scene maps/piazza --robots 3 --strategy coordinated \\
        --seed 0 --record runs/x --rate 10
"""

import sys

from viscover_ros.cli import main

if __name__ == '__main__':
    sys.exit(main(['launch'] + sys.argv[1:]))
