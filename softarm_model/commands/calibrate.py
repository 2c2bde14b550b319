"""Calibrate the stiffness laws EI(T) and AE(T) from the static holds of recorded bags."""
import os
import sys

import numpy as np

from softarm_model.analysis import robust
from softarm_model.analysis.calibrate import calibrate, law_degree, METHODS
from softarm_model.bag.recording_io import TRACKER
from softarm_model.commands.common import add_params_argument, CommandError, dump_json, \
    json_text, node_extras, params_from, stage
from softarm_model.commands.common import finite_float
from softarm_model.commands.outputs import check_output, check_replace
from softarm_model.files import write_atomic
from softarm_model.model import save_params

REPORT_JSON, REPORT_MD, REPORT_PNG = 'calibration.json', 'calibration.md', 'calibration.png'


def add_arguments(parser):
    """Declare the options of ``softarm calibrate``."""
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='rosbag2 directory or .mcap file with tensions and tracker poses')
    add_params_argument(parser)
    parser.add_argument('--out', default='params.yaml', metavar='FILE',
                        help='calibrated params YAML to write (default: params.yaml)')
    parser.add_argument('--force', action='store_true',
                        help='overwrite an existing --out: an empty file or one softarm wrote '
                             '(its "# softarm-output:" line)')
    parser.add_argument('--report-dir', metavar='DIR',
                        help=f'where {REPORT_JSON}, {REPORT_MD} and {REPORT_PNG} go '
                             '(default: the directory of --out)')
    parser.add_argument('--method', choices=METHODS, default='two-stage',
                        help="two-stage: the paper's per-trial fit then laws (default); "
                             'joint: law coefficients fitted to all holds at once')
    parser.add_argument('--ei-law', default='linear', metavar='FORM',
                        help='EI(|T1 - T2|): constant, linear (default, eq. 35) or a degree')
    parser.add_argument('--ae-law', default='5', metavar='FORM',
                        help='AE(T1 + T2): constant, linear or a degree (default 5, eq. 36)')
    parser.add_argument('--marker-arc', metavar='X,X,...',
                        help='undeformed arc positions of the markers [m] (default: the '
                             "bag's metadata, else evenly spaced with the last at the tip)")
    parser.add_argument('--hold-window', type=finite_float, default=0.5, metavar='S',
                        help='window over which a hold must be steady [s] (default 0.5)')
    parser.add_argument('--hold-tolerance', type=finite_float, metavar='N',
                        help='allowed tension variation in that window [N] (default: from '
                             'the noise)')
    parser.add_argument('--hold-min', type=finite_float, default=0.5, metavar='S',
                        help='shortest hold [s] (default 0.5)')
    parser.add_argument('--hold-settle', type=finite_float, default=0.2, metavar='S',
                        help='time trimmed from each end of a hold [s] (default 0.2)')
    parser.add_argument('--outlier-sigma', type=finite_float, default=robust.OUTLIER_K,
                        metavar='K',
                        help='reject tracker samples beyond K robust sigmas of their hold '
                             f'(default {robust.OUTLIER_K:g}, the rule of docs/discover.md)')
    parser.add_argument('--tracker-sigma', type=finite_float, metavar='M',
                        help='tracker noise per axis [m] (default: the scatter within the '
                             'holds; needed when each hold has a single pose)')
    parser.add_argument('--tension-sigma', type=finite_float, default=0.0, metavar='N',
                        help='extra tension uncertainty [N] added to the intervals')
    parser.add_argument('--salvage', action='store_true',
                        help='read what can be read from damaged bags')
    parser.add_argument('--no-plot', action='store_true', help=f'skip {REPORT_PNG}')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')


def _marker_arc(text):
    if not text:
        return None
    try:
        return [float(v) for v in text.split(',')]
    except ValueError:
        raise CommandError(f'--marker-arc must be comma-separated numbers, got {text!r}')


def _check_options(args):
    for name in ('hold_window', 'hold_min', 'outlier_sigma'):
        if not getattr(args, name) > 0:
            raise CommandError(f'--{name.replace("_", "-")} must be positive')
    if args.hold_settle < 0 or args.tension_sigma < 0:
        raise CommandError('--hold-settle and --tension-sigma must not be negative')
    for name in ('hold_tolerance', 'tracker_sigma'):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise CommandError(f'--{name.replace("_", "-")} must be positive')
    law_degree(args.ei_law)
    law_degree(args.ae_law)
    check_replace(args.out, args.force, args.bags)
    report_dir = _report_dir(args)
    check_output(report_dir, args.bags, option='--report-dir')
    for name in (REPORT_JSON, REPORT_MD, REPORT_PNG):
        check_output(os.path.join(report_dir, name), args.bags, directory=False,
                     option='--report-dir')


def _report_dir(args):
    return args.report_dir or os.path.dirname(os.path.abspath(args.out))


def read_bags(paths, salvage=False):
    """Read every bag; return (recordings, accounts), naming the bag that lacks data."""
    from softarm_model.bag import read_recording
    recordings, accounts = [], []
    for path in paths:
        recording, account = read_recording(path, salvage=salvage)
        if recording.tension_stamps.size == 0:
            raise CommandError(f'{path}: no tension samples (tendon_tensions); calibration '
                               'needs the measured tensions')
        if recording.tracker_stamps.size == 0:
            raise CommandError(f'{path}: no tracker samples (/tracker/tip_pose); calibration '
                               'needs the measured tip')
        recordings.append(recording)
        accounts.append(account)
    return recordings, accounts


def _write_params(result, args):
    """Write the calibrated params atomically, keeping the non-model keys of --params."""
    source = 'SYNTHETIC data' if result.synthetic else 'recorded data'
    header = (f'# Stiffness laws calibrated by softarm calibrate ({result.method}) from '
              f'{source}: {", ".join(args.bags)}\n'
              f'# EI on |T1 - T2| in {list(result.ei.calibrated_range)} N, AE on T1 + T2 '
              f'in {list(result.ae.calibrated_range)} N; see {REPORT_MD}\n')
    save_params(result.params, args.out, extra=node_extras(args.params), header=header)


def _mm(value):
    return '-' if value is None else f'{1e3 * value:.2f}'


def _interval(value, ci, digits=4):
    lo, hi = ci
    hi_text = 'inf' if hi is None else f'{hi:.{digits}g}'
    return f'{value:.{digits}g} [{lo:.{digits}g}, {hi_text}]'


def render_markdown(report):
    """Render the human-readable report: trials, laws, held-out errors, warnings."""
    lines = ['# Stiffness calibration', '']
    if report['synthetic']:
        lines += ['**SYNTHETIC DATA**: every bag came from the simulator.', '']
    held = report['heldout']
    lines += [f"Method: `{report['method']}` ("
              + ("the paper's two stages: per-trial [AE, EI] (eq. 33-34), then the laws "
                 '(eq. 35-36)' if report['method'] == 'two-stage' else
                 'law coefficients fitted jointly to every hold')
              + f"). Held-out scheme: {held['scheme']}.", '',
              '## Trials', '',
              '| # | bag | T1 [N] | T2 [N] | samples (outliers) | tip x, y [mm] | EI [N m^2] '
              '(95 %) | AE [N] (95 %) | held-out before / after [mm] | note |',
              '|---|---|---|---|---|---|---|---|---|---|']
    for t in report['trials']:
        note = '; '.join(t['poorly_determined'])
        lines.append(
            f"| {t['trial']} | {t['recording']} | {t['tensions'][0]:.3f} | "
            f"{t['tensions'][1]:.3f} | {t['samples']} ({t['outliers']}) | "
            f"{1e3 * t['tip'][0]:.2f}, {1e3 * t['tip'][1]:.2f} | "
            f"{_interval(t['EI'], t['EI_ci95'])} | {_interval(t['AE'], t['AE_ci95'])} | "
            f"{_mm(t['heldout'].get('before_rms_m'))} / {_mm(t['heldout'].get('after_rms_m'))}"
            f"{' (extrapolated)' if t['heldout'].get('extrapolated') else ''} | {note} |")
    lines += ['', '## Laws (coefficients highest power first, 95 % intervals)', '']
    for name in ('EI', 'AE'):
        law = report[name]
        lines.append(f"- **{name}**({law['drive']}), degree {law['degree']}, calibrated range "
                     f"{law['calibrated_range'][0]:.3g}-{law['calibrated_range'][1]:.3g} N, "
                     f"{law['trials_used']} trials at {law['levels']} levels, chi2/dof "
                     + ('-' if law['chi2_per_dof'] is None else f"{law['chi2_per_dof']:.2f}"))
        for power, (c, ci) in enumerate(zip(law['coefficients'], law['ci95'])):
            lines.append(f"  - T^{law['degree'] - power}: {c:.6g} [{ci[0]:.6g}, {ci[1]:.6g}]")
    lines += ['', '## Tip error on held-out trials (3-D distance per tracker sample)', '',
              '| | mean [mm] | rms [mm] | p95 [mm] | max [mm] | samples |',
              '|---|---|---|---|---|---|']
    rows = [('before', held['before']), ('after', held['after']),
            ('extrapolated trials, before', held['extrapolation']['before']),
            ('extrapolated trials, after', held['extrapolation']['after'])]
    for key, s in rows:
        lines.append(f"| {key} | {_mm(s['mean'])} | {_mm(s['rms'])} | {_mm(s['p95'])} | "
                     f"{_mm(s['max'])} | {s['samples']} |")
    lines += ['', f"{held['trials']} trials held out one at a time, each inside the tension "
              'range of the others; trials at the ends of the range (extrapolation) are shown '
              'apart. Noise floor (tracker scatter within the holds, rms): '
              f"{_mm(held['noise_floor_m'])} mm.", '',
              '## All tracker samples with the calibrated params (what replay reports)', '']
    for bag, s in zip(report['bags'], report['in_sample']):
        lines.append(f"- {bag['path']}: before rms {_mm(s['before']['rms'])} mm, after rms "
                     f"{_mm(s['after']['rms'])} mm over {s['after']['samples']} samples")
    if report['warnings']:
        lines += ['', '## Warnings', ''] + [f'- {w}' for w in report['warnings']]
    return '\n'.join(lines) + '\n'


def _print_summary(report, out, files, stream):
    tag = ' [SYNTHETIC DATA]' if report['synthetic'] else ''
    print(f"calibrated {len(report['trials'])} trials ({report['method']}){tag}", file=stream)
    print(f"{'#':>3} {'T1':>7} {'T2':>7} {'n':>4} {'EI [N m2]':>10} {'AE [N]':>9}  note",
          file=stream)
    for t in report['trials']:
        print(f"{t['trial']:>3} {t['tensions'][0]:7.3f} {t['tensions'][1]:7.3f} "
              f"{t['samples']:>4} {t['EI']:10.5f} {t['AE']:9.1f}  "
              + '; '.join(t['poorly_determined']), file=stream)
    for name in ('EI', 'AE'):
        law = report[name]
        coeffs = ', '.join(f'{c:.5g}' for c in law['coefficients'])
        print(f"{name}({law['drive']}) = polyval([{coeffs}]) on "
              f"{law['calibrated_range'][0]:.3g}-{law['calibrated_range'][1]:.3g} N", file=stream)
    held = report['heldout']
    print(f"held-out tip error rms: before {_mm(held['before']['rms'])} mm, after "
          f"{_mm(held['after']['rms'])} mm, noise floor {_mm(held['noise_floor_m'])} mm",
          file=stream)
    print(f'wrote {out}' + ''.join(f', {f}' for f in files), file=stream)


def _screened(account, number, recording, report):
    """Return the bag's message account with the robust rule's rejections."""
    outliers = sum(t['outliers'] for t in report['trials'] if t['recording'] == number)
    duplicates = int(np.count_nonzero(robust.duplicate_mask(
        recording.tracker_stamps, recording.tip, recording.tip_phi)))
    return robust.add_to_account(account, TRACKER, {'outlier': outliers,
                                                    'duplicate': duplicates})


def report_dict(result):
    """Return calibration.json (the report) of a ``Calibration``."""
    def law(fit):
        return {'law': fit.name, 'drive': {'bend': '|T1 - T2|',
                                           'axial': 'T1 + T2'}[fit.drive],
                'degree': fit.degree, 'coefficients': list(fit.coefficients),
                'ci95': [list(c) for c in fit.ci95],
                'covariance': fit.covariance.tolist(),
                'calibrated_range': list(fit.calibrated_range),
                'trials_used': fit.trials_used, 'levels': fit.levels,
                'chi2_per_dof': fit.chi2 / fit.dof if fit.dof > 0 else None,
                'birge_factor': fit.birge, 'condition_number': fit.condition,
                'suggested_degree': fit.suggested_degree, 'warnings': list(fit.warnings)}
    trials = []
    for number, (t, f) in enumerate(zip(result.trials, result.trial_fits)):
        trials.append({
            'trial': number, 'recording': t.recording, 'start': t.start, 'end': t.end,
            'tensions': t.tensions.tolist(), 'bend_drive': t.bend, 'axial_drive': t.axial,
            'directions': t.directions.tolist(), 'samples': t.samples,
            'outliers': t.outliers, 'tip': t.tip.tolist(),
            'tip_scatter': t.tip_scatter.tolist(), 'tracker_noise': t.noise.tolist(),
            'markers': None if t.markers is None else t.markers.tolist(),
            'EI': f.ei, 'EI_ci95': list(f.ei_ci95), 'AE': f.ae, 'AE_ci95': list(f.ae_ci95),
            'fit_error_m': f.fit_error_m, 'poorly_determined': list(f.poorly_determined),
            'heldout': result.heldout['per_trial'][number]})
    return {'synthetic': result.synthetic, 'method': result.method,
            'methods_available': list(METHODS), 'trials': trials, 'EI': law(result.ei),
            'AE': law(result.ae),
            'heldout': {k: v for k, v in result.heldout.items() if k != 'per_trial'},
            'in_sample': result.in_sample, 'skipped_holds': result.skipped,
            'warnings': list(result.warnings)}


def run(args):
    """Read the bags, calibrate, write params, report and plot."""
    _check_options(args)
    params = params_from(args)
    if params.spatial:
        from softarm_model.commands import static_cases
        recording, _ = static_cases.read(args.bags[0], params, args.salvage)
        if static_cases.applies(params, recording):
            stage(f'fitting the stiffness on every marker of the {static_cases.unit(recording)}')
            return static_cases.calibrate(args, params)
        stage('fitting the stiffness on the time series, held out in time')
        return static_cases.calibrate_series(args, params)
    stage('reading the bags')
    recordings, accounts = read_bags(args.bags, args.salvage)
    hold_options = {'window_s': args.hold_window, 'tolerance_n': args.hold_tolerance,
                    'min_duration_s': args.hold_min, 'settle_s': args.hold_settle}
    stage('fitting EI and AE on the static holds')
    result = calibrate(recordings, params, ei_law=args.ei_law, ae_law=args.ae_law,
                       method=args.method, hold_options=hold_options,
                       marker_arc=_marker_arc(args.marker_arc),
                       outlier_sigma=args.outlier_sigma, tracker_sigma=args.tracker_sigma,
                       tension_sigma=args.tension_sigma, names=args.bags)
    report = report_dict(result)
    report['bags'] = [{'path': path, 'messages': _screened(account, number, rec, report)}
                      for number, (path, account, rec) in
                      enumerate(zip(args.bags, accounts, recordings))]
    report['params_in'] = args.params
    report['params_out'] = args.out
    report['laws_before'] = {'EI': list(params.ei.coefficients),
                             'AE': list(params.ae.coefficients)}
    report_dir = _report_dir(args)
    os.makedirs(report_dir, exist_ok=True)
    stage('writing the params, report and plot')
    _write_params(result, args)
    files = [os.path.join(report_dir, name) for name in (REPORT_JSON, REPORT_MD)]
    write_atomic(files[0], json_text(report, indent=1))
    write_atomic(files[1], render_markdown(report))
    if not args.no_plot:
        from softarm_model.plots.calibrate import plot_calibration
        files.append(os.path.join(report_dir, REPORT_PNG))
        plot_calibration(result, files[-1])
    if args.json:
        dump_json(report, sys.stdout, indent=1)
        print()
    else:
        _print_summary(report, args.out, files, sys.stdout)
    for warning in result.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    return 0
