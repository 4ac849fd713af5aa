#!/usr/bin/env bash
# Run the whole test suite (installing first if needed), in two stages so that a mistake fails
# in minutes: first the fast tests that start no ROS 2 process, then the ROS and system tests
# (markers in pytest.ini). Arguments go to pytest and then run as one stage, e.g.
# `scripts/test.sh test/test_reward.py` or `scripts/test.sh -m ros`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export AMENT_PREFIX_PATH=$PWD/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}
if [ $# -gt 0 ]; then
  exec .venv/bin/python -m pytest "$@"
fi
echo '[test] stage 1 of 2: the fast tests (no ROS 2 process)'
.venv/bin/python -m pytest -m 'not ros and not slow'
echo '[test] stage 2 of 2: the ROS 2 and system tests'
exec .venv/bin/python -m pytest -m 'ros or slow'
