"""Run the benchmark from the source tree: ``python benchmarks/bench.py [viscover bench options]``.

The same as ``viscover bench`` (the package viscover_ros/bench/ holds the measurements;
baseline.py beside this file is the plain SPEC.md implementation they are compared with).
"""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from viscover_ros import cli

if __name__ == '__main__':
    sys.exit(cli.main(['bench'] + sys.argv[1:]))
