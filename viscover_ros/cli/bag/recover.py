"""``viscover bag recover``: rewrite a bag whose recorder was killed from its complete chunks."""

from viscover_ros.cli import options

HELP = DESCRIPTION = ('rewrite a truncated bag from its complete chunks, keeping the original as '
                      'BAG.mcap.truncated (then .truncated.1, ...)')


def parents():
    return [options.bag()]


def main(args):
    from viscover_ros.runs import bags

    print(bags.recover(args.bag)['line'])
    return 0
