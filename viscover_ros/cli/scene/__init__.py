"""``viscover scene``: the scene bundle verbs, one module per sub-verb."""

from viscover_ros.cli.scene import build, fetch, info, synth

HELP = 'build, inspect, synthesise or fetch scene bundles'
DESCRIPTION = 'Scene bundles: points, voxel grid, cameras, occupancy grid (map_server PGM + YAML).'
SUBVERBS = {'build': build, 'info': info, 'synth': synth, 'fetch': fetch}
