"""Replay a recorded bag through the model and report how well it predicts the tip."""
import os
import sys
import time

import numpy as np

from softarm_model.analysis import replay as stats, robust
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.live import feed_recording, LiveFeed
from softarm_model.analysis.online import DEFAULT_SIGMA_M, LEVELS, trackable
from softarm_model.analysis.recording import predict
from softarm_model.analysis.residuals import describe_samples, high_frequency_noise
from softarm_model.bag import cdr, read_recording, recording_topics, Topic, write_bag, \
    write_recording
from softarm_model.bag.recording_io import MARKERS, SHAPE, SYNTHETIC_LABEL, TIP_POSE, \
    TRACKER, TYPES
from softarm_model.commands.common import add_params_argument, CommandError, dump_json, \
    params_from
from softarm_model.commands.common import finite_float
from softarm_model.commands.outputs import OutputDir
from softarm_model.model import EFFECTS, read_ros_parameters, save_params
from softarm_model.model.inputs import NEGATIVE_TOLERANCE_N, TENDON_NAMES
from softarm_model.names import NODE_SHAPE, NODE_TIP_POSE


def _orientation_errors(recording, prediction):
    """Tip orientation errors [rad]: the 3-D rotation angle, or the planar angle about z."""
    if prediction.quaternion is not None and recording.tip_quaternion is not None:
        return stats.rotation_errors(recording.tip_quaternion, prediction.quaternion)
    return stats.angle_errors(recording.tip_phi, prediction.phi)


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
                        help='also play the tensions through a shape_node that replay starts '
                             'itself, and compare its outputs with the offline predictions')
    parser.add_argument('--max-tension-gap', type=finite_float, default=stats.MAX_GAP_PERIODS,
                        metavar='PERIODS',
                        help='reject a pose whose tensions are interpolated over a gap longer '
                             'than this many median tension periods as tension_gap '
                             f'(default {stats.MAX_GAP_PERIODS:g}; 0: never)')
    parser.add_argument('--online', metavar='NAME[,NAME...]',
                        help='also run the online estimator (an EKF, analysis/online.py) '
                             'tracking these parameters, e.g. ei_scale or '
                             'ei_scale,tendon_bias.tendon_1; replay.json gains '
                             'online_tip_error_m, open_loop_tip_error_m, online_final')
    parser.add_argument('--online-settle', type=finite_float, default=10.0, metavar='S',
                        help='--online: score the samples after this many seconds from the '
                             'start of the recording (default 10)')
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


def input_settings(path, params=None):
    """Return (tendon_names, negative_tolerance) of a params file (the node's keys) or defaults."""
    values = read_ros_parameters(path) if path else {}
    default = tuple(params.tendon_names) if params is not None else TENDON_NAMES
    names = values.get('tendon_names', default)
    tolerance = values.get('negative_tolerance', NEGATIVE_TOLERANCE_N)
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) and n for n in names) \
            or len(set(names)) != len(names) or not names:
        raise ValueError(f'{path}: tendon_names must be a non-empty list of distinct names, got '
                         f'{names!r}')
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) or \
            not 0.0 <= tolerance <= 100.0:
        raise ValueError(f'{path}: negative_tolerance must be a number in [0, 100] N, got '
                         f'{tolerance!r}')
    return tuple(names), float(tolerance)


def analyse(params, recording, account, max_gap=stats.MAX_GAP_PERIODS):
    """Predict every tracker (and marker) sample; return (report dict, arrays for output)."""
    started = time.perf_counter()
    prediction = stats.without_gaps(recording, predict(params, recording),
                                    params.time_offset, max_gap)
    solve_s = time.perf_counter() - started
    account = stats.complete_account(account, TRACKER, prediction.covered, prediction.valid,
                                     prediction.gap)
    unscreened = prediction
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
            _orientation_errors(recording, prediction)[valid]), 180.0 / np.pi),
        'shape': None,
        'holds': stats.hold_table(find_holds(recording), recording.tip, prediction.sensor,
                                  prediction.directions, start=recording.start),
        'solve_time_s': solve_s,
        'outside_calibrated_range': stats.outside_calibrated(prediction),
        'tracker_faults': faults.summary(),
    }
    arrays = {'prediction': prediction, 'errors': errors}
    if recording.markers is not None and recording.markers.shape[0]:
        # The tracker rule screens the tip poses; the marker samples are accounted apart.
        arc, points, at = stats.predict_markers(params, recording, unscreened)
        account = stats.complete_account(account, MARKERS, at.covered, at.valid)
        report['shape'] = dict(stats.shape_stats(recording.markers, points, params.length),
                               marker_arc_positions_m=arc.tolist())
        arrays['markers'] = points
    if params.markers:
        stats.check_marker_count(params, recording)
        if recording.markers is None:
            points = np.zeros((0, 0, 3))
        report['markers_error_m'] = stats.markers_error(params, recording, prediction,
                                                        points)
    report['messages'] = account
    return report, arrays


def _online_names(args, params):
    """Return the --online names (checked: an unknown one is a one-line error), or ()."""
    if getattr(args, 'online', None) is None:
        return ()
    names = [n.strip() for n in args.online.split(',') if n.strip()]
    if not args.online_settle >= 0:
        raise CommandError(f'--online-settle must be >= 0 s, got {args.online_settle:g}')
    try:
        trackable(params, names)
    except ValueError as err:
        raise CommandError(f'--online: {err}') from None
    return tuple(names)


def _three(stats_dict):
    return {k: stats_dict[k] for k in ('mean', 'rms', 'max')}


def run_online_replay(args, params, recording, arrays, report):
    """Run the estimator over the replayed samples; add its keys to ``report``."""
    prediction, errors = arrays['prediction'], arrays['errors']
    rows = np.flatnonzero(prediction.valid)
    residual = recording.tip[rows] - prediction.sensor[rows]
    noise = high_frequency_noise(residual, describe_samples(
        recording.tracker_stamps[rows], prediction.tensions[rows],
        prediction.directions[rows], prediction.phi[rows], prediction.sensor[rows], []))
    sigma = noise['sigma_m'] if noise else DEFAULT_SIGMA_M
    # The node's input path (analysis.live): the same rules and alignment, message by message.
    feed = LiveFeed(params, args.online_names, sigma_m=sigma)
    estimator = feed.estimator
    run = feed_recording(feed, recording, rows)
    after = run.stamps >= recording.start + args.online_settle
    online = stats.error_stats(np.linalg.norm(run.residual[after], axis=1))
    used = rows[np.isin(recording.tracker_stamps[rows], run.stamps[after])]
    open_loop = stats.error_stats(errors[used])     # the same samples
    report['online_tip_error_m'] = _three(online)
    report['open_loop_tip_error_m'] = _three(open_loop)
    report['online_final'] = dict(run.final)
    sigma_used = [float(v) for v in estimator.sigma_m]
    report['online'] = {
        'parameters': list(run.names), 'settle_s': args.online_settle,
        'samples': int(np.count_nonzero(after)),
        'final_sigma': run.final_sigma(),
        'noise_sigma_m': sigma_used,
        'noise_method': noise['method'] if noise else f'assumed {DEFAULT_SIGMA_M:g} m',
        'floor_m': float(np.linalg.norm(sigma_used)),
        'counts': run.counts, 'rejected': dict(feed.rejected),
        'frozen': run.frozen, 'frozen_reason': estimator.frozen_reason,
        'at_bound': [n for n, b in zip(run.names, run.at_bound) if b],
        'health': {'final': LEVELS[run.level[-1]] if run.level.size else None,
                   'final_ratio': float(run.ratio[-1]) if run.ratio.size else None,
                   'samples': {level: int(np.count_nonzero(run.level == i))
                               for i, level in enumerate(LEVELS)}},
        'cpu_per_sample_s': run.cpu_s / max(run.stamps.size, 1),
        'note': 'online errors are of the prediction made before each sample was seen'}
    return run


def _fmt(value, scale=1.0, digits=2):
    return '-' if value is None else f'{value * scale:.{digits}f}'


def print_report(report, stream=None):
    """Print the summary and the hold table (the paper's Table I layout); stdout by default."""
    stream = sys.stdout if stream is None else stream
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
    for marker in report.get('markers_error_m') or ():
        lines.append(f'marker {marker["name"]} error [mm]: mean {_fmt(marker["mean"], 1e3)}, '
                     f'RMS {_fmt(marker["rms"], 1e3)}, max {_fmt(marker["max"], 1e3)}')
    if report.get('online_tip_error_m'):
        on, off = report['online_tip_error_m'], report['open_loop_tip_error_m']
        final = ', '.join(f'{k} {v:.4g}' for k, v in report['online_final'].items())
        lines.append(f'online ({final}) tip error after {report["online"]["settle_s"]:g} s '
                     f'[mm]: mean {_fmt(on["mean"], 1e3)}, RMS {_fmt(on["rms"], 1e3)}; open '
                     f'loop mean {_fmt(off["mean"], 1e3)}, RMS {_fmt(off["rms"], 1e3)}; floor '
                     f'{_fmt(report["online"]["floor_m"], 1e3)}')
    shape = report['shape']
    if shape:
        err = shape['error_m']
        lines.append(f'shape error at {len(shape["per_marker_rms_m"])} markers [mm]: mean '
                     f'{_fmt(err["mean"], 1e3)}, RMS {_fmt(err["rms"], 1e3)}, max '
                     f'{_fmt(err["max"], 1e3)} (max '
                     f'{_fmt(shape["error_percent_length"]["max"])} % of L)')
    if report['holds']:
        count = len(report['holds'][0]['tension_n'])
        heads = ' '.join(f'{f"T{k + 1} [N]":>7}' for k in range(count))
        lines.append(f'{"hold":>4} {"t [s]":>7} {heads} {"dir":<9} '
                     f'{"x_meas":>8} {"y_meas":>8} {"x_pred":>8} {"y_pred":>8} '
                     f'{"err [mm]":>8} {"n":>5}')
        for i, row in enumerate(report['holds'], 1):
            tensions = ' '.join(f'{t:>7.2f}' for t in row['tension_n'])
            lines.append(
                f'{i:>4} {row["start_s"]:>7.1f} {tensions} {row["direction"]:<9} '
                f'{row["measured"]["x"]:>8.4f} {row["measured"]["y"]:>8.4f} '
                f'{row["predicted"]["x"]:>8.4f} {row["predicted"]["y"]:>8.4f} '
                f'{row["error_m"] * 1e3:>8.2f} {row["samples"]:>5}')
    print('\n'.join(lines), file=stream)


def _prediction_arrays(recording, prediction, errors):
    """Collect the predicted curves at every tracker stamp for the predictions bag."""
    n, result = recording.tracker_stamps.size, prediction.result
    nodes = result.x.shape[-1] if result is not None else 1
    spatial = result is not None and result.spatial
    keys = ('x', 'y', 'z', 'quaternion') if spatial else ('x', 'y', 'phi')
    curves = {k: np.full((n, nodes, 4) if k == 'quaternion' else (n, nodes), np.nan)
              for k in keys}
    if result is not None:
        for key in curves:
            curves[key][prediction.covered] = getattr(result, key)
    return dict(curves, stamps=recording.tracker_stamps, tip_error=errors)


def run(args):
    """Replay the bag: print the summary, write replay.json, the predictions bag, plots."""
    params = params_from(args)
    tendon_names, tolerance = input_settings(args.params, params)
    if not args.max_tension_gap >= 0:
        raise CommandError(f'--max-tension-gap must be >= 0, got {args.max_tension_gap}')
    args.online_names = _online_names(args, params)
    with OutputDir(args.out, [args.bag], 'softarm replay') as out:
        report, bag_dir = _run(args, params, out, tendon_names, tolerance)
    print_report(report)
    if report['outside_calibrated_range']:
        print(f'warning: {report["outside_calibrated_range"]} of {report["samples"]} poses '
              f'evaluate a stiffness law outside its calibrated tension range',
              file=sys.stderr)
    if report.get('through_node'):
        node = report['through_node']
        print(f'through shape_node: {node["compared"]} tension samples, max tip difference '
              f'{node["max_difference_m"]:.3g} m ({"agrees" if node["agrees"] else "DIFFERS"})')
    print(f'wrote {os.path.join(args.out, "replay.json")} and {bag_dir}')
    return 0 if not report.get('through_node') or report['through_node']['agrees'] else 2


def _run(args, params, out, tendon_names, tolerance):
    online_names = getattr(args, 'online_names', ())
    progress = _Progress((4 if args.no_plots else 5) + bool(online_names))
    try:
        progress.stage('reading bag')
        recording, account = read_recording(args.bag, salvage=args.salvage,
                                            tendon_names=tendon_names,
                                            negative_tolerance=tolerance)
        progress.done()
        if not recording.tracker_stamps.size or not recording.tension_stamps.size:
            raise ValueError(f'{args.bag}: no usable tension or tracker messages '
                             f'(read {account["read"]}, rejected {account["rejected"]})')
        progress.stage(f'solving {recording.tracker_stamps.size} poses')
        report, arrays = analyse(params, recording, account, args.max_tension_gap)
        progress.done()
        if not report['samples']:
            raise ValueError(f'{args.bag}: no tracker pose could be predicted (rejected: '
                             f'{report["messages"]["rejected"]})')
        if online_names:
            progress.stage(f'online estimation of {", ".join(args.online_names)}')
            online_run = run_online_replay(args, params, recording, arrays, report)
            progress.done()
        progress.stage('writing predictions bag')
        bag_dir = os.path.join(args.out, 'predictions')
        write_recording(recording, out.path('predictions'), compression='zstd',
                        predictions=_prediction_arrays(recording, arrays['prediction'],
                                                       arrays['errors']))
        report['outputs'] = {'predictions_bag': bag_dir, 'plots': []}
        progress.done()
        if not args.no_plots:
            progress.stage('plotting')
            from softarm_model.plots.replay import replay_plots
            paths = replay_plots(recording, arrays['prediction'], arrays['errors'], out.tmp,
                                 params)
            if arrays.get('markers') is not None and params.markers:
                from softarm_model.analysis.cases import case_index
                from softarm_model.plots.replay import body_shapes
                paths.append(body_shapes(recording, arrays['prediction'], arrays['markers'],
                                         os.path.join(out.tmp, 'body_shapes.png'),
                                         case_index(recording)))
            if online_names:
                from softarm_model.plots.online import online_plot
                paths.append(online_plot(online_run, os.path.join(out.tmp, 'online.png'),
                                         recording.start, args.online_settle))
            report['outputs']['plots'] = [out.final(p) for p in paths]
            progress.done()
        if args.through_node:
            progress.stage('playing through shape_node')
            node = compare_with_node(args, params, recording, out.tmp, tolerance)
            report['through_node'] = dict(node, node_bag=out.final(node['node_bag']))
        progress.stage('writing replay.json')
        with open(out.path('replay.json'), 'w', encoding='utf-8') as stream:
            dump_json(report, stream, indent=1)
            stream.write('\n')
        out.commit()
        progress.done()
    finally:
        progress.close()
    return report, bag_dir


NODE_TOLERANCE_M = 1e-9      # the node and the offline solve must agree to this
NODE_DOMAIN_IDS = range(80, 100)
NODE_FAIL_WAIT_S = 0.25      # offline failed: wait this long for a (wrong) answer


def _node_params(params, path, negative_tolerance=NEGATIVE_TOLERANCE_N,
                 tendon_names=TENDON_NAMES):
    """Write the node's params file: the model, the reader's input contract, lossless QoS."""
    save_params(params.replace(time_offset=0.0), path, extra={
        'tendon_names': list(tendon_names),
        'negative_tolerance': negative_tolerance,      # the value the bag reader used
        'stamp_future_tolerance': 0.0,                 # recorded stamps: as the bag reader
        'markers.enabled': False,
        'qos.input.reliability': 'reliable', 'qos.input.depth': 1000,
        'qos.output.reliability': 'reliable', 'qos.output.depth': 1000})


def compare_with_node(args, params, recording, out_dir=None,
                      negative_tolerance=NEGATIVE_TOLERANCE_N):
    """
    Play the tensions through a running shape_node; compare with the offline solves.

    The node infers tendon directions from the stream itself, so the tension messages go
    in stamp order, one at a time; its tip and shape for each message are compared with
    the offline solve for that message's tensions and the directions inferred up to it.
    Its outputs are recorded in DIR/through_node/. Both sides failing on the same inputs
    (nothing published, offline not converged) agree.
    """
    out_dir = args.out if out_dir is None else out_dir
    domain_id = args.domain_id if args.domain_id is not None else \
        NODE_DOMAIN_IDS[os.getpid() % len(NODE_DOMAIN_IDS)]
    if domain_id not in NODE_DOMAIN_IDS:
        raise CommandError(f'--domain-id must be in 80-99, got {domain_id}')
    tensions = recording_topics(recording)[0]
    stamps = np.asarray(tensions.log_times)
    params_file = os.path.join(out_dir, 'through_node_params.yaml')
    _node_params(params, params_file, negative_tolerance)
    offline = predict(params.replace(time_offset=0.0), recording,
                      stamps=recording.tension_stamps)
    from softarm_model.ros.harness import NodeRun
    run = NodeRun(params_file, domain_id, os.path.join(out_dir, 'through_node.log'))
    try:
        run.connect()
        first = np.flatnonzero(offline.valid)
        if first.size and first[0] == 0:
            run.probe(tensions.payloads[0], int(stamps[0]))
        answered = [run.ask(payload, stamp, timeout=None if ok else NODE_FAIL_WAIT_S)
                    for payload, stamp, ok in
                    _progress(zip(tensions.payloads, stamps, offline.valid), stamps.size)]
    finally:
        run.close()
    tips, shapes = run.answers[NODE_TIP_POSE], run.answers[NODE_SHAPE]
    got = np.flatnonzero(answered)
    topics = [tensions,
              Topic(TIP_POSE, TYPES[TIP_POSE], stamps[got].tolist(),
                    [tips[s] for s in stamps[got]]),
              Topic(SHAPE, TYPES[SHAPE], stamps[got].tolist(),
                    [shapes[s] for s in stamps[got]])]
    bag = write_bag(os.path.join(out_dir, 'through_node'), topics, compression='zstd')
    difference = _largest_difference(offline, topics[1], topics[2], got) if got.size else 0.0
    same_failures = bool(np.array_equal(np.asarray(answered, bool), offline.valid))
    return {'domain_id': domain_id, 'published': int(stamps.size),
            'answered': int(got.size), 'compared': int(got.size),
            'failed_both': int(np.count_nonzero(~offline.valid & ~np.asarray(answered, bool))),
            'max_difference_m': difference, 'tolerance_m': NODE_TOLERANCE_M,
            'agrees': same_failures and difference <= NODE_TOLERANCE_M,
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
