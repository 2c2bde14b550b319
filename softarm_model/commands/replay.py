"""Replay a recorded bag through the model and report how well it predicts the tip."""
import os
import shutil
import signal
import struct
import subprocess
import sys
import time

import numpy as np

from softarm_model.analysis import replay as stats, robust
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import predict
from softarm_model.bag import cdr, read_recording, recording_topics, Topic, write_bag, \
    write_recording
from softarm_model.bag.recording_io import MARKERS, NEGATIVE_LIMIT_N, SHAPE, \
    SYNTHETIC_LABEL, TIP_POSE, TRACKER, TYPES
from softarm_model.commands.common import add_params_argument, CommandError, dump_json, \
    params_from
from softarm_model.model import EFFECTS, save_params


def add_arguments(parser):
    """Declare the options of ``softarm replay``."""
    parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a .mcap file')
    add_params_argument(parser)
    parser.add_argument('--out', metavar='DIR', default=os.path.join('out', 'replay'),
                        help='output directory (default: out/replay)')
    parser.add_argument('--salvage', action='store_true',
                        help='use the readable part of a truncated or corrupt bag')
    parser.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    parser.add_argument('--through-node', action='store_true',
                        help='also play the tensions through a running shape_node and '
                             'compare its outputs with the offline predictions')
    parser.add_argument('--domain-id', type=int, metavar='ID',
                        help='ROS_DOMAIN_ID for --through-node, 80-99 (default: from the '
                             'process id)')


class _Progress:
    """Stage progress on stderr (tqdm), silent when stderr is not a terminal."""

    def __init__(self, stages):
        from tqdm import tqdm
        self.bar = tqdm(total=stages, file=sys.stderr, disable=not sys.stderr.isatty(),
                        unit='step', leave=False)

    def stage(self, name):
        self.bar.set_description(name)

    def done(self):
        self.bar.update()

    def close(self):
        self.bar.close()


def _effects(params):
    return {name: effect.value(params) for name, effect in EFFECTS.items()
            if effect.value(params) != effect.null}


def analyse(params, recording, account):
    """Predict every tracker (and marker) sample; return (report dict, arrays for output)."""
    started = time.perf_counter()
    prediction = predict(params, recording)
    solve_s = time.perf_counter() - started
    account = stats.complete_account(account, TRACKER, prediction.covered, prediction.valid)
    prediction, account, faults = robust.screen_prediction(recording, prediction, account,
                                                           TRACKER)
    errors = stats.tip_errors(recording.tip, prediction.sensor)
    valid = prediction.valid
    tip = stats.error_stats(errors[valid])
    report = {
        'bag': recording.metadata.get('bag'),
        'synthetic': bool(recording.synthetic),
        'data_label': SYNTHETIC_LABEL if recording.synthetic else 'measured data',
        'description': recording.description,
        'length_m': params.length,
        'effects': _effects(params),
        'samples': int(np.count_nonzero(valid)),
        'tip_error_m': tip,
        'tip_error_mm': stats.scale_stats(tip, 1e3),
        'tip_error_percent_length': stats.scale_stats(tip, 100.0 / params.length),
        'orientation_error_deg': stats.scale_stats(stats.error_stats(
            stats.angle_errors(recording.tip_phi, prediction.phi)[valid]), 180.0 / np.pi),
        'shape': None,
        'holds': stats.hold_table(find_holds(recording), recording.tip, prediction.sensor,
                                  prediction.directions, start=_start(recording)),
        'solve_time_s': solve_s,
        'tracker_faults': faults.summary(),
    }
    arrays = {'prediction': prediction, 'errors': errors}
    if recording.markers is not None and recording.markers.shape[0]:
        arc, points, at = stats.predict_markers(params, recording, prediction)
        account = stats.complete_account(account, MARKERS, at.covered, at.valid)
        report['shape'] = dict(stats.shape_stats(recording.markers, points, params.length),
                               marker_arc_positions_m=arc.tolist())
    report['messages'] = account
    return report, arrays


def _start(recording):
    stamps = [s[0] for s in (recording.tension_stamps, recording.tracker_stamps) if s.size]
    return min(stamps) if stamps else 0.0


def _fmt(value, scale=1.0, digits=2):
    return '-' if value is None else f'{value * scale:.{digits}f}'


def print_report(report, stream=sys.stdout):
    """Print the summary and the hold table (the paper's Table I layout)."""
    label = 'SYNTHETIC data' if report['synthetic'] else 'measured data'
    msgs = report['messages']
    rejected = ', '.join(f'{k}={v}' for k, v in msgs['rejected'].items()) or 'none'
    tip, pct = report['tip_error_mm'], report['tip_error_percent_length']
    ori = report['orientation_error_deg']
    lines = [f'{report["bag"]}: {label}. {report["description"]}'.rstrip(),
             f'messages: {msgs["read"]} read, {msgs["used"]} used, rejected: {rejected}'
             + (f'; {msgs["reordered"]} out of order (sorted)' if msgs['reordered'] else ''),
             f'tip error over {report["samples"]} samples [mm]: mean {_fmt(tip["mean"])}, '
             f'RMS {_fmt(tip["rms"])}, p95 {_fmt(tip["p95"])}, max {_fmt(tip["max"])} '
             f'(RMS {_fmt(pct["rms"])} %, max {_fmt(pct["max"])} % of L)',
             f'orientation error [deg]: mean {_fmt(ori["mean"])}, RMS {_fmt(ori["rms"])}, '
             f'max {_fmt(ori["max"])}']
    shape = report['shape']
    if shape:
        err = shape['error_m']
        lines.append(f'shape error at {len(shape["per_marker_rms_m"])} markers [mm]: mean '
                     f'{_fmt(err["mean"], 1e3)}, RMS {_fmt(err["rms"], 1e3)}, max '
                     f'{_fmt(err["max"], 1e3)} (max '
                     f'{_fmt(shape["error_percent_length"]["max"])} % of L)')
    if report['holds']:
        lines.append(f'{"hold":>4} {"t [s]":>7} {"T1 [N]":>7} {"T2 [N]":>7} {"dir":<9} '
                     f'{"x_meas":>8} {"y_meas":>8} {"x_pred":>8} {"y_pred":>8} '
                     f'{"err [mm]":>8} {"n":>5}')
        for i, row in enumerate(report['holds'], 1):
            lines.append(
                f'{i:>4} {row["start_s"]:>7.1f} {row["tension_n"][0]:>7.2f} '
                f'{row["tension_n"][1]:>7.2f} {row["direction"]:<9} '
                f'{row["measured"]["x"]:>8.4f} {row["measured"]["y"]:>8.4f} '
                f'{row["predicted"]["x"]:>8.4f} {row["predicted"]["y"]:>8.4f} '
                f'{row["error_m"] * 1e3:>8.2f} {row["samples"]:>5}')
    print('\n'.join(lines), file=stream)


def _prediction_arrays(recording, prediction, errors):
    """Collect the predicted curves at every tracker stamp for the predictions bag."""
    n, result = recording.tracker_stamps.size, prediction.result
    nodes = result.x.shape[-1] if result is not None else 1
    curves = {k: np.full((n, nodes), np.nan) for k in ('x', 'y', 'phi')}
    if result is not None:
        for key in curves:
            curves[key][prediction.covered] = getattr(result, key)
    return dict(curves, stamps=recording.tracker_stamps, tip_error=errors)


def run(args):
    """Replay the bag: print the summary, write replay.json, the predictions bag, plots."""
    params = params_from(args)
    progress = _Progress(4 if args.no_plots else 5)
    try:
        progress.stage('reading bag')
        recording, account = read_recording(args.bag, salvage=args.salvage)
        progress.done()
        if not recording.tracker_stamps.size or not recording.tension_stamps.size:
            raise ValueError(f'{args.bag}: no usable tension or tracker messages '
                             f'(read {account["read"]}, rejected {account["rejected"]})')
        progress.stage(f'solving {recording.tracker_stamps.size} poses')
        report, arrays = analyse(params, recording, account)
        progress.done()
        if not report['samples']:
            raise ValueError(f'{args.bag}: no tracker pose could be predicted (rejected: '
                             f'{report["messages"]["rejected"]})')
        os.makedirs(args.out, exist_ok=True)
        progress.stage('writing predictions bag')
        bag_dir = os.path.join(args.out, 'predictions')
        write_recording(recording, bag_dir, compression='zstd',
                        predictions=_prediction_arrays(recording, **arrays))
        report['outputs'] = {'predictions_bag': bag_dir, 'plots': []}
        progress.done()
        if not args.no_plots:
            progress.stage('plotting')
            from softarm_model.plots.replay import replay_plots
            report['outputs']['plots'] = replay_plots(recording, arrays['prediction'],
                                                      arrays['errors'], args.out)
            progress.done()
        if args.through_node:
            progress.stage('playing through shape_node')
            report['through_node'] = compare_with_node(args, params, recording)
        progress.stage('writing replay.json')
        with open(os.path.join(args.out, 'replay.json'), 'w', encoding='utf-8') as stream:
            dump_json(report, stream, indent=1)
            stream.write('\n')
        progress.done()
    finally:
        progress.close()
    print_report(report)
    if report.get('through_node'):
        node = report['through_node']
        print(f'through shape_node: {node["compared"]} tension samples, max tip difference '
              f'{node["max_difference_m"]:.3g} m ({"agrees" if node["agrees"] else "DIFFERS"})')
    print(f'wrote {os.path.join(args.out, "replay.json")} and {bag_dir}')
    return 0 if not report.get('through_node') or report['through_node']['agrees'] else 2


NODE_TOLERANCE_M = 1e-9      # the node and the offline solve must agree to this
NODE_DOMAIN_IDS = range(80, 100)
NODE_START_S = 60.0          # the node warms its solver up before it subscribes
NODE_ANSWER_S = 5.0          # wait at most this long for the node's answer to one input


def _node_params(params, path):
    """Write the node's params file: the model, and inputs and outputs that lose nothing."""
    save_params(params.replace(time_offset=0.0), path, extra={
        'negative_tolerance': -NEGATIVE_LIMIT_N,       # the bag reader's limit
        'markers.enabled': False,
        'qos.input.reliability': 'reliable', 'qos.input.depth': 1000,
        'qos.output.reliability': 'reliable', 'qos.output.depth': 1000})


def _stamp_ns(raw):
    """Header stamp [ns] of a serialized stamped message (sec, nanosec after the header)."""
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


class _NodeRun:
    """A shape_node subprocess in an isolated ROS domain, and our end of its topics."""

    def __init__(self, params_file, domain_id, log_path):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.rclpy = rclpy
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        executable = shutil.which('shape_node', path=os.path.dirname(sys.executable)) or \
            shutil.which('shape_node')
        if executable is None:
            raise CommandError('--through-node: the shape_node executable is not installed')
        self.log = open(log_path, 'w', encoding='utf-8')
        self.process = subprocess.Popen(
            [executable, '--ros-args', '--params-file', params_file], env=env,
            stdout=self.log, stderr=subprocess.STDOUT)
        saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            self.context = rclpy.context.Context()
            rclpy.init(context=self.context, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
        finally:
            if saved is None:
                del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
            else:
                os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node('softarm_replay', context=self.context)
        self.publisher = self.node.create_publisher(JointState, 'tendon_tensions', qos)
        self.answers = {'tip_pose': {}, 'shape': {}}
        self.subscriptions = [
            self.node.create_subscription(kind, topic, self._store(topic), qos, raw=True)
            for kind, topic in ((PoseStamped, 'tip_pose'), (Path, 'shape'))]
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _store(self, topic):
        def store(raw):
            self.answers[topic][_stamp_ns(raw)] = bytes(raw)
        return store

    def _spin_until(self, done, timeout):
        deadline = time.monotonic() + timeout
        while not done():
            if self.process.poll() is not None:
                raise CommandError(f'--through-node: shape_node exited with code '
                                   f'{self.process.returncode} (log: {self.log.name})')
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def connect(self):
        """Wait until the node's topics are matched both ways."""
        if not self._spin_until(lambda: self.publisher.get_subscription_count() > 0 and
                                all(s.get_publisher_count() > 0 for s in self.subscriptions),
                                NODE_START_S):
            raise CommandError(f'--through-node: shape_node did not connect within '
                               f'{NODE_START_S:g} s (log: {self.log.name})')

    def ask(self, payload, stamp_ns):
        """Publish one tension message; wait for the node's tip and shape for its stamp."""
        self.publisher.publish(payload)
        return self._spin_until(lambda: all(stamp_ns in a for a in self.answers.values()),
                                NODE_ANSWER_S)

    def close(self):
        """Stop our end, then the node we started (SIGINT, then kill if it hangs)."""
        try:
            self.executor.shutdown()
            self.node.destroy_node()
            self.rclpy.try_shutdown(context=self.context)
        finally:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            self.log.close()


def compare_with_node(args, params, recording):
    """
    Play the tensions through a running shape_node; compare with the offline solves.

    The node infers tendon directions from the stream itself, so the tension messages go
    in stamp order, one at a time; its tip and shape for each message are compared with
    the offline solve for that message's tensions and the directions inferred up to it.
    Its outputs are recorded in DIR/through_node/.
    """
    domain_id = args.domain_id if args.domain_id is not None else \
        NODE_DOMAIN_IDS[os.getpid() % len(NODE_DOMAIN_IDS)]
    if domain_id not in NODE_DOMAIN_IDS:
        raise CommandError(f'--domain-id must be in 80-99, got {domain_id}')
    tensions = recording_topics(recording)[0]
    stamps = np.asarray(tensions.log_times)
    params_file = os.path.join(args.out, 'through_node_params.yaml')
    _node_params(params, params_file)
    run = _NodeRun(params_file, domain_id, os.path.join(args.out, 'through_node.log'))
    try:
        run.connect()
        answered = [run.ask(payload, stamp) for payload, stamp in
                    _progress(zip(tensions.payloads, stamps), stamps.size)]
    finally:
        run.close()
    offline = predict(params.replace(time_offset=0.0), recording,
                      stamps=recording.tension_stamps)
    tips, shapes = run.answers['tip_pose'], run.answers['shape']
    got = np.flatnonzero(answered)
    topics = [tensions,
              Topic(TIP_POSE, TYPES[TIP_POSE], stamps[got].tolist(),
                    [tips[s] for s in stamps[got]]),
              Topic(SHAPE, TYPES[SHAPE], stamps[got].tolist(),
                    [shapes[s] for s in stamps[got]])]
    bag = write_bag(os.path.join(args.out, 'through_node'), topics, compression='zstd')
    difference = _largest_difference(offline, topics[1], topics[2], got)
    return {'domain_id': domain_id, 'published': int(stamps.size),
            'answered': int(got.size), 'compared': int(got.size),
            'max_difference_m': difference, 'tolerance_m': NODE_TOLERANCE_M,
            'agrees': bool(got.size == stamps.size and difference <= NODE_TOLERANCE_M),
            'node_bag': bag}


def _progress(items, total):
    from tqdm import tqdm
    return tqdm(items, total=total, desc='through shape_node', unit='msg', file=sys.stderr,
                disable=not sys.stderr.isatty(), leave=False)


def _columns(topic, prefix):
    """Return the x and y columns of the decoded messages, in message order."""
    groups = cdr.decode_many(topic.msgtype, topic.payloads)
    bad = [g.error for g in groups if g.error is not None]
    if bad or not groups:
        raise CommandError(f'--through-node: {topic.name} messages from the node do not '
                           f'decode: {bad[:1]}')
    shape = (len(topic.payloads),) + groups[0].columns[prefix + 'x'].shape[1:]
    xs, ys = np.full(shape, np.nan), np.full(shape, np.nan)
    for group in groups:
        xs[group.index] = group.columns[prefix + 'x']
        ys[group.index] = group.columns[prefix + 'y']
    return xs, ys


def _largest_difference(offline, tips, shapes, index):
    """Largest coordinate difference [m] between the node's outputs and offline solves."""
    if not index.size:
        return float('inf')
    result = offline.result
    tip_x, tip_y = _columns(tips, 'pose.position.')
    path_x, path_y = _columns(shapes, 'poses.pose.position.')
    if path_x.shape[1] != result.x.shape[1]:
        return float('inf')
    return float(max(np.max(np.abs(tip_x - result.x[index, -1])),
                     np.max(np.abs(tip_y - result.y[index, -1])),
                     np.max(np.abs(path_x - result.x[index])),
                     np.max(np.abs(path_y - result.y[index]))))
