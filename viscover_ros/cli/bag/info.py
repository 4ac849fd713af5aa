"""``viscover bag info``: a bag's topics, types and message counts (runs.bags, no rclpy)."""

from viscover_ros.cli import options

HELP = DESCRIPTION = ('print the topics, types and message counts of a bag whose MCAP CRCs and '
                      'metadata.yaml check')


def parents():
    return [options.bag()]


def main(args):
    from viscover_ros.runs import bags

    for topic, (msgtype, count) in bags.info(args.bag).items():
        print(f'{count:8d}  {topic}  [{msgtype}]')
    return 0
