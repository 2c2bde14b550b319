"""``softarm calibrate`` and ``softarm discover`` on 3-D recordings: static cases, time series."""
import os
import sys

import numpy as np

from softarm_model.analysis import cases as static
from softarm_model.commands.common import CommandError, dump_json, json_text, node_extras
from softarm_model.files import write_atomic
from softarm_model.model import save_params
from softarm_model.model.effects import arm_params


def applies(params, recording):
    """
    Return True for a 3-D arm's static cases (the metadata lists them): fitted here.

    Time series, planar or 3-D, with holds or without, go through the time-series
    calibrate and discover.
    """
    return bool(arm_params(params).spatial) and not static.from_holds(recording)


def unit(recording):
    """Return what the cases are: 'static cases' (the metadata lists them) or 'static holds'."""
    return 'static holds' if static.from_holds(recording) else 'static cases'


def read(path, params, salvage=False):
    """Read a bag with the params' tendon names; return (recording, account)."""
    from softarm_model.bag import read_recording
    recording, account = read_recording(path, salvage=salvage,
                                        tendon_names=arm_params(params).tendon_names)
    if not recording.tracker_stamps.size or not recording.tension_stamps.size:
        raise CommandError(f'{path}: no usable tension or tracker messages')
    return recording, account


def messages(account, recording, rejected):
    """Return the message account with the samples the cases excluded (tip and markers)."""
    from softarm_model.analysis.robust import add_to_account
    from softarm_model.names import MARKERS, TRACKER
    account = add_to_account(account, TRACKER, rejected)
    return add_to_account(account, MARKERS, rejected) if recording.markers is not None \
        else account


def replay_errors(params, recording, account):
    """Per-marker errors of ``params`` on every sample, exactly as ``softarm replay``."""
    from softarm_model.commands.replay import analyse
    report, _ = analyse(params, recording, account)
    tip = report['tip_error_m']
    markers = report.get('markers_error_m') or [
        {'name': static.TIP, **{k: tip[k] for k in ('mean', 'rms', 'max')}}]
    return markers, tip


def write_params(params, path, source, header):
    """Write ``params`` (replay and the loader read it as is) with a comment header."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    save_params(arm_params(params), path, extra=node_extras(source), header=header)


def _write_calibration(args, report):
    """Write calibration.json beside ``--out``; return its path (None: printed as --json)."""
    report_dir = args.report_dir or os.path.dirname(os.path.abspath(args.out))
    os.makedirs(report_dir, exist_ok=True)
    path = os.path.join(report_dir, 'calibration.json')
    write_atomic(path, json_text(report, indent=1))
    if args.json:
        dump_json(report, sys.stdout, indent=1)
        print()
        return None
    return path


def _mm(stats):
    return ', '.join(f'{m["name"]} {m["mean"] * 1e3:.1f}/{m["rms"] * 1e3:.1f}' for m in stats)


def calibrate(args, params):
    """Calibrate on the static cases of one bag; write params and calibration.json."""
    if len(args.bags) != 1:
        raise CommandError('a 3-D recording is calibrated alone: give one bag')
    recording, account = read(args.bags[0], params, args.salvage)
    fitted, report = static.calibrate_cases(recording, params)
    header = (f'# Body stiffness calibrated by softarm calibrate ({unit(recording)}, every '
              f'marker) '
              f'from {"SYNTHETIC" if recording.synthetic else "recorded"} data: '
              f'{args.bags[0]}\n# leave-one-case-out errors in calibration.json\n')
    write_params(fitted, args.out, args.params, header)
    from softarm_model.model import load_params
    written = load_params(args.out)
    report['replay_error_m'], report['replay_tip_error_m'] = \
        replay_errors(written, recording, account)
    report.update(bag=args.bags[0], params_in=args.params, params_out=args.out,
                  synthetic=bool(recording.synthetic),
                  messages=messages(account, recording, report.pop('rejected')))
    path = _write_calibration(args, report)
    if path is None:
        return 0
    values = ', '.join(f'{k} {v["value"]:.4g}' for k, v in report['parameters'].items())
    print(f'{args.bags[0]}: {len(report["cases"])} {unit(recording)}, markers '
          f'{", ".join(report["markers"])}; fitted {values} in {report["time_s"]:.1f} s')
    print(f'marker error mean/RMS [mm], start:      {_mm(report["start_error_m"])}')
    print(f'marker error mean/RMS [mm], fitted:     {_mm(report["replay_error_m"])}')
    print(f'marker error mean/RMS [mm], held out:   {_mm(report["heldout_error_m"])} '
          f'(leave-one-case-out)')
    print(f'wrote {args.out} and {path}')
    return 0


def _tip_stats(resid, length):
    """Return [{name: 'tip', mean, rms, max, mean_percent_length}] of residuals (n, 3)."""
    from softarm_model.analysis.calibrate import error_stats
    stats = error_stats(np.linalg.norm(resid, axis=1))
    return [{'name': static.TIP, **stats, 'mean_percent_length':
             None if stats['mean'] is None else 100.0 * stats['mean'] / length}]


def calibrate_series(args, params):
    """Calibrate a 3-D arm's stiffness on a time series; write params and calibration.json."""
    from softarm_model.analysis.calibrate.series import calibrate_series as fit_series
    from softarm_model.analysis.robust import account_rejections
    if len(args.bags) != 1:
        raise CommandError('a 3-D recording is calibrated alone: give one bag')
    recording, account = read(args.bags[0], params, args.salvage)
    result = fit_series(recording, params, tracker_noise=args.tracker_sigma)
    length = arm_params(params).length
    parameters = {}
    for j, knob in enumerate(result.knobs):
        lo, hi = result.ci95[j]
        parameters[knob.name] = {
            'value': knob.physical(result.values[j]), 'meaning': knob.meaning,
            'ci95': None if not np.isfinite([lo, hi]).all() else
            [knob.physical(lo), knob.physical(hi)]}
    report = {
        'kind': 'time_series', 'samples': result.samples, 'holds': result.holds,
        'folds': result.folds, 'knobs': [k.name for k in result.knobs],
        'parameters': parameters,
        'noise_floor_m': result.noise['floor_m'], 'noise': result.noise,
        'start_error_m': _tip_stats(result.start_resid, length),
        'fitted_error_m': _tip_stats(result.fitted_resid, length),
        'heldout_error_m': _tip_stats(result.heldout_resid, length),
        'heldout_note': f'each of {result.folds} contiguous time blocks predicted by the '
                        'stiffness fitted without it',
        'tracker_faults': result.screen.summary(), 'evaluations': result.evaluations}
    header = (f'# Stiffness calibrated by softarm calibrate (time series, held out in time) '
              f'from {"SYNTHETIC" if recording.synthetic else "recorded"} data: '
              f'{args.bags[0]}\n# held-out errors in calibration.json\n')
    write_params(result.params, args.out, args.params, header)
    from softarm_model.model import load_params
    written = load_params(args.out)
    account = messages(account, recording, account_rejections(result.screen))
    report['replay_error_m'], report['replay_tip_error_m'] = \
        replay_errors(written, recording, account)
    report.update(bag=args.bags[0], params_in=args.params, params_out=args.out,
                  synthetic=bool(recording.synthetic), messages=account)
    path = _write_calibration(args, report)
    if path is None:
        return 0
    values = ', '.join(f'{k} {v["value"]:.4g}' for k, v in parameters.items())
    print(f'{args.bags[0]}: {result.samples} tracker samples ({result.holds} holds), '
          f'{result.folds} held-out blocks; fitted {values}')
    print(f'tip error mean/RMS [mm], start:      {_mm(report["start_error_m"])}')
    print(f'tip error mean/RMS [mm], held out:   {_mm(report["heldout_error_m"])} '
          f'(noise floor {report["noise_floor_m"] * 1e3:.2f} mm RMS)')
    print(f'wrote {args.out} and {path}')
    return 0


def _chosen(effect):
    """One selected effect for the summary: its estimate, or each parameter's with its CI."""
    if 'parameters' not in effect:
        return f'{effect["effect"]} = {effect["estimate"]:.4g}'
    parts = []
    for name, value in effect['parameters'].items():
        ci = effect['ci95'].get(name)
        parts.append(f'{name} = {value:.4g}' if ci is None else
                     f'{name} = {value:.4g} (95% CI {ci[0]:.4g} .. {ci[1]:.4g})')
    return f'{effect["effect"]}: {", ".join(parts)}'


def discover(args, params, effects):
    """Discover on the static cases; write report.json and params_updated.yaml."""
    recording, account = read(args.bag, params, args.salvage)
    updated, report = static.discover_cases(recording, params, effects=effects,
                                            max_effects=args.max_effects)
    report.update(bag=args.bag, params_file=args.params, synthetic=bool(recording.synthetic),
                  messages=messages(account, recording, report.pop('rejected')))
    if getattr(updated, 'registered', False):
        report['tracker_registration_note'] = (
            'tracker_registration is a property of the tracker frame, not of the arm: it is '
            'not in params_updated.yaml; re-register the tracker (or transform its poses)')
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, 'params_updated.yaml')
    if report['explained'] or args.write_unexplained:
        header = (f'# softarm discover ({unit(recording)}) added '
                  f'{", ".join(e["effect"] for e in report["selected_effects"]) or "nothing"} '
                  f'on {args.bag}\n')
        if report.get('params_session'):
            header += (f'# marker mounts (measurement side) of session '
                       f'{report["params_session"]}, the bag\'s last; every session\'s are '
                       f'in report.json\n')
        write_params(updated, path, args.params, header)
        report['params_updated'] = path
    else:
        if os.path.exists(path):
            os.remove(path)
        report['params_updated'] = None
    write_atomic(os.path.join(args.out, 'report.json'), json_text(report, indent=1) + '\n')
    print(f'{args.bag}: {len(report["cases"])} {unit(recording)}, leave-one-case-out '
          f'({report["time_s"]:.1f} s)')
    for trials in report['rounds']:
        for t in trials:
            print(f'  {t["effect"]:<24} held-out gain {t["heldout_gain_m"] * 1e3:+.2f} mm, '
                  f'{t["cases_improved"] * 100:.0f} % of cases, z {t["paired_z"]:.2f}'
                  f'{"  CLAIMED" if t["claimed"] else ""}')
    chosen = ', '.join(_chosen(e) for e in report['selected_effects']) or 'none'
    print(f'added: {chosen}')
    print(f'held-out marker error mean/RMS [mm], before: {_mm(report["before_heldout_error_m"])}')
    print(f'held-out marker error mean/RMS [mm], after:  {_mm(report["after_heldout_error_m"])}')
    print(f'wrote {os.path.join(args.out, "report.json")}'
          + (f' and {path}' if report['params_updated'] else ''))
    return 0
