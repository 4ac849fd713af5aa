"""``viscover bag recover``: rewrite a cut or damaged bag from its intact chunks (runs.bags)."""

from viscover_ros.cli import options

HELP = DESCRIPTION = ('rewrite a cut or damaged bag from its intact chunks, keeping the '
                      'original as BAG.mcap.truncated or .damaged (then .1, ...); write a '
                      'missing or unreadable metadata.yaml again from the MCAP file')


def parents():
    return [options.bag()]


def main(args):
    from viscover_ros.runs import bags

    print(bags.recover(args.bag)['line'])
    return 0
