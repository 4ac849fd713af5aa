"""``viscover bag``: the recorded bag verbs, one module per sub-verb."""

from viscover_ros.cli.bag import info, recover

HELP = 'inspect or repair a recorded rosbag2 (MCAP) folder'
DESCRIPTION = ('Inspect a recorded bag, or repair one whose recorder was killed (no '
               'metadata.yaml, a truncated MCAP), whose MCAP file was damaged, or whose '
               'metadata.yaml is unreadable.')
SUBVERBS = {'info': info, 'recover': recover}
