"""``viscover bag play``: replay a recorded bag into a live graph, as ``ros2 bag play`` does
(ros.player, with the timing of runs.replay)."""

from viscover_ros.cli import options

HELP = 'replay a bag into the live ROS graph (RViz, Foxglove, your own nodes)'
DESCRIPTION = ('Publish every recorded topic again with its recorded type and QoS (latched '
               'topics reach late subscribers), the recorded bytes paced by their timestamps at '
               '--rate; optionally part of the bag (--start, --duration), in a loop, with '
               '/clock for nodes run with use_sim_time. Signed team messages are replayed as '
               'recorded: a live team refuses them as replays. Ctrl-C stops.')
DEFAULT_CLOCK_HZ = 40.0  # [Hz] of --clock without a value, as ros2 bag play's


def parents():
    return [options.bag(), options.OWN,
            options.domain("ROS_DOMAIN_ID to play into (default: the environment's)")]


def add_arguments(parser):
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: every recorded topic)')
    parser.add_argument('--rate', type=options.POSITIVE, default=1.0,
                        help='playback speed, 2 is twice as fast (default 1)')
    parser.add_argument('--start', type=options.number(float, 0.0), default=0.0, metavar='S',
                        help='begin S seconds of bag time after its first message; the last '
                        'messages of latched topics before it are published first (default 0)')
    parser.add_argument('--duration', type=options.POSITIVE, metavar='S',
                        help='play S seconds of bag time (default: to the end)')
    parser.add_argument('--loop', action='store_true',
                        help='play again from --start at the end, until Ctrl-C')
    parser.add_argument('--clock', type=options.POSITIVE, nargs='?', const=DEFAULT_CLOCK_HZ,
                        metavar='HZ', help='publish the bag time on /clock at HZ (wall time; '
                        f'default {DEFAULT_CLOCK_HZ:g} when given without a value)')
    parser.add_argument('--delay', type=options.number(float, 0.0), default=0.5, metavar='S',
                        help='wait S seconds before each pass, for subscribers to be matched '
                        "(default 0.5; a volatile topic's subscriber not matched yet misses "
                        'what is published)')
    parser.add_argument('--wait-for-subscribers', action='store_true',
                        help='before playing, wait until every played topic has a matched '
                        'subscriber (so a test loses nothing)')


def main(args):
    from viscover_ros.ros.player import Player

    Player(args.bag, topics=args.topics, rate=args.rate, start=args.start,
           duration=args.duration, loop=args.loop, clock_hz=args.clock, delay=args.delay,
           wait_for_subscribers=args.wait_for_subscribers,
           domain_id=args.domain_id).run()
    return 0
