"""``viscover bag``: the recorded bag verbs, one module per sub-verb."""

from viscover_ros.cli.bag import info, play, recover

HELP = 'inspect, repair or replay a recorded rosbag2 (MCAP) folder'
DESCRIPTION = ('Inspect a recorded bag, or repair one whose recorder was killed (no '
               'metadata.yaml, a truncated MCAP), whose MCAP file was damaged, or whose '
               'metadata.yaml is unreadable; or play one back into a live graph.')
SUBVERBS = {'info': info, 'recover': recover, 'play': play}
