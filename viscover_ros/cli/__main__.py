"""python -m viscover_ros.cli: the viscover command."""

import sys

from viscover_ros.cli import main

sys.exit(main())
