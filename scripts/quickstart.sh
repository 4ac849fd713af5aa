#!/usr/bin/env bash
# Install everything into ./.venv, then run the main job on the embedded synthetic piazza:
# an episode with 2 coordinated robots that prints its metrics and writes runs/quickstart.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export AMENT_PREFIX_PATH=$PWD/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}
exec .venv/bin/viscover run --scene maps/piazza --robots 2 --strategy coordinated --seed 0 \
  --out runs/quickstart "$@"
