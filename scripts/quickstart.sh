#!/usr/bin/env bash
# Install everything into ./.venv, then run the main job through the ROS 2 graph on the embedded
# synthetic piazza: the launcher with 2 coordinated robots, recording a bag (rosbag2, MCAP),
# printing the metrics and where the bag and the figure are (runs/quickstart-<time>/).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export AMENT_PREFIX_PATH=$PWD/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}
exec .venv/bin/viscover launch --scene maps/piazza --robots 2 --strategy coordinated --seed 0 \
  --rate 10 --record "runs/quickstart-$(date +%Y%m%d-%H%M%S)" "$@"
