"""Play a bag's tendon tensions into a running shape_node, at recorded speed (no ros2 bag)."""
import sys
import time

import numpy as np

from softarm_model.bag import cdr, read_bag
from softarm_model.bag.recording_io import TENDONS, TENSIONS
from softarm_model.commands.common import CommandError, finite_float, stage
from softarm_model.names import NAMESPACE, NODE_TENSIONS, topic_name_problem

JOINT_STATE = 'sensor_msgs/msg/JointState'
WAIT_S = 10.0           # default wait for a subscriber before playing


def add_arguments(parser):
    """Declare the options of ``softarm play``."""
    parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a .mcap file')
    parser.add_argument('--rate', type=finite_float, default=1.0,
                        help='playback speed factor (2: twice as fast)')
    parser.add_argument('--loop', action='store_true',
                        help='play again from the start until Ctrl-C; header stamps move on '
                             'by one bag length per pass, so the node sees one time line')
    parser.add_argument('--topic', metavar='T',
                        help="topic to publish on (default: the bag's own, "
                             f'{TENSIONS}, where launch/shape.launch.xml puts the node)')
    parser.add_argument('--params', metavar='F',
                        help="the node's params file: its tendon_names replace the bag's "
                             f'{", ".join(TENDONS)} (in tendon order)')
    parser.add_argument('--restamp', action='store_true',
                        help='stamp each message with the clock at publish time instead of '
                             'the recorded stamp')
    parser.add_argument('--duration', type=finite_float, metavar='S',
                        help='play only the first S seconds of the bag')
    parser.add_argument('--max-messages', type=int, metavar='N',
                        help='play only the first N tension messages')
    parser.add_argument('--wait', type=finite_float, default=WAIT_S, metavar='S',
                        help='wait up to S seconds for a subscriber before playing')
    parser.add_argument('--clock', action='store_true',
                        help='also publish /clock (rosgraph_msgs/Clock) at the stamp of each '
                             'message, for a node started with use_sim_time:=true')


def _tension_topic(bag):
    """Return the bag's tension topic: /softarm/tendon_tensions, or its only JointState."""
    if TENSIONS in bag.topics:
        return bag.topics[TENSIONS]
    joint = [t for t in bag.topics.values() if t.msgtype == JOINT_STATE]
    if len(joint) != 1:
        present = ', '.join(f'{t.name} ({t.msgtype})' for t in bag.topics.values()) or 'none'
        raise CommandError(f'{bag.path}: no {TENSIONS} (sensor_msgs/msg/JointState) topic; '
                           f'topics present: {present}')
    return joint[0]


def _tendon_names(path):
    """Return the node's tendon_names from its params file."""
    from softarm_model.model.params import read_ros_parameters
    names = read_ros_parameters(path).get('tendon_names', list(TENDONS))
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise CommandError(f'{path}: tendon_names must be a list of names, got {names!r}')
    return names


def _rename(payloads, names):
    """Re-encode JointState messages with the bag's tendon names mapped to ``names``."""
    mapping = dict(zip(TENDONS, names))
    out = []
    for raw in payloads:
        message = cdr.decode(JOINT_STATE, raw)
        message['name'] = [mapping.get(n, n) for n in message['name']]
        out.append(cdr.encode(JOINT_STATE, message))
    return out


def _select(args, topic):
    """Return (log times [ns], payloads) in time order, cut to --duration / --max-messages."""
    times = np.asarray(topic.log_times, dtype=np.int64)
    order = np.argsort(times, kind='stable')
    times = times[order]
    payloads = [topic.payloads[i] for i in order]
    if args.duration is not None and times.size:
        span = min(int(args.duration * 1e9), int(times[-1] - times[0]))
        keep = int(np.searchsorted(times, times[0] + span, side='right'))
        times, payloads = times[:keep], payloads[:keep]
    if args.max_messages is not None:
        times, payloads = times[:args.max_messages], payloads[:args.max_messages]
    if not times.size:
        raise CommandError(f'{args.bag}: no tension message to play on {topic.name}')
    return times, payloads


def _listeners(node, topic):
    """Return the other JointState topics that have subscribers (where a node listens)."""
    return sorted(name for name, types in node.get_topic_names_and_types()
                  if JOINT_STATE in types and name != topic and node.count_subscribers(name))


def _nobody_listens(node, publisher, wait):
    """Say that nothing subscribes to the played topic, and where a node does listen."""
    others = _listeners(node, publisher.topic_name)
    hint = (f'JointState is subscribed on {", ".join(others)}: play there with --topic '
            f'{others[0]}' if others else
            f'a plain `ros2 run softarm_model shape_node` listens on /{NODE_TENSIONS}: play '
            f'there with --topic /{NODE_TENSIONS}, or start the node in {NAMESPACE} '
            f'(ros2 launch softarm_model shape.launch.xml)')
    print(f'softarm play: no subscriber on {publisher.topic_name} after {wait:g} s; {hint}; '
          f'playing anyway', file=sys.stderr)


def _wait_until(clock, target_ns):
    """Sleep until the clock reaches ``target_ns``; return the clock then [ns]."""
    while True:
        now = clock.now().nanoseconds
        if now >= target_ns:
            return now
        time.sleep(min((target_ns - now) * 1e-9, 0.05))


def _check(args):
    if not args.rate > 0:
        raise CommandError(f'--rate must be > 0, got {args.rate}')
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f'--duration must be > 0, got {args.duration}')
    if args.max_messages is not None and args.max_messages < 1:
        raise CommandError(f'--max-messages must be >= 1, got {args.max_messages}')
    if not args.wait >= 0:
        raise CommandError(f'--wait must be >= 0, got {args.wait}')
    problem = None if args.topic is None else topic_name_problem(args.topic)
    if problem:
        raise CommandError(f'--topic {args.topic!r} is not a ROS topic name: it {problem}')


def run(args):
    """Publish the bag's tension messages on the node's input topic at recorded speed."""
    _check(args)
    topic = _tension_topic(read_bag(args.bag))
    times, payloads = _select(args, topic)
    if args.params:
        names = _tendon_names(args.params)
        if list(names[:len(TENDONS)]) != list(TENDONS):
            payloads = _rename(payloads, names)
    try:
        stamps = cdr.header_stamps_ns(payloads)
    except ValueError as err:
        raise CommandError(f'{args.bag}: a message on {topic.name} has no header stamp: '
                           f'{err}') from None
    period = int(np.median(np.diff(times))) if times.size > 1 else 0
    shift_per_pass = int(stamps.max() - stamps.min()) + period
    out_topic = topic.name if args.topic is None else args.topic

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from softarm_model.ros.convert import stamp_from_ns
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    sent, passes, started, interrupted = 0, 0, time.monotonic(), False
    try:
        node = rclpy.create_node('softarm_play', context=context)
        clock = node.get_clock()
        publisher = node.create_publisher(
            JointState, out_topic,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        clock_pub = node.create_publisher(Clock, '/clock', 10) if args.clock else None
        deadline = time.monotonic() + args.wait
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        if publisher.get_subscription_count() == 0:
            _nobody_listens(node, publisher, args.wait)
        while not interrupted:
            start = clock.now().nanoseconds
            try:
                for i, raw in enumerate(payloads):
                    now = _wait_until(clock, start + (times[i] - times[0]) / args.rate)
                    if args.restamp:
                        raw = cdr.with_header_stamp(raw, now)
                    elif passes:
                        raw = cdr.with_header_stamp(raw, stamps[i] + passes * shift_per_pass)
                    if clock_pub is not None:   # sim time: the clock reads this stamp
                        stamp = now if args.restamp else stamps[i] + passes * shift_per_pass
                        clock_pub.publish(Clock(clock=stamp_from_ns(int(stamp))))
                    publisher.publish(raw)
                    sent += 1
                    stage(f'pass {passes + 1}, {i + 1}/{len(payloads)} messages, '
                          f'{(times[i] - times[0]) * 1e-9:.1f} s of bag time')
            except KeyboardInterrupt:       # Ctrl-C ends a --loop (or any) playback
                interrupted = True
            passes += 1
            interrupted = interrupted or not args.loop
        # Let reliable deliveries finish before the publisher goes away.
        publisher.wait_for_all_acked(Duration(seconds=2.0))
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    print(f'played {sent} tension messages from {args.bag} on {out_topic} '
          f'({passes} pass{"es" if passes != 1 else ""}, {time.monotonic() - started:.1f} s, '
          f'rate {args.rate:g})')
    return 0
