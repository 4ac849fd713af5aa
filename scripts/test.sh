#!/usr/bin/env bash
# Run the whole test suite (installing first if needed). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export AMENT_PREFIX_PATH=$PWD/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}
exec .venv/bin/python -m pytest "$@"
