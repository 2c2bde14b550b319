"""Find the catalog effect a recorded bag needs, add it, report the error before and after."""
import dataclasses
import os
import sys

from softarm_model.analysis import robust
from softarm_model.analysis.discover import discover, Verdict
from softarm_model.bag import read_recording
from softarm_model.bag.recording_io import TRACKER
from softarm_model.commands.common import add_bag_arguments, json_text, node_extras, \
    params_from
from softarm_model.commands.common import finite_float
from softarm_model.commands.common import stage as set_stage
from softarm_model.commands.outputs import check_output
from softarm_model.files import write_atomic
from softarm_model.model import EFFECTS, save_params
from softarm_model.model.effects import arm_params


def add_arguments(parser):
    """Declare the options of ``softarm discover``."""
    add_bag_arguments(parser, 'discover')
    parser.add_argument('--folds', type=int, default=5,
                        help='contiguous time blocks for held-out scoring (default 5; '
                             'recordings with few holds use leave-one-hold-out)')
    parser.add_argument('--max-effects', type=int, default=2,
                        help='most effects to add (default 2; 0 only scores the candidates)')
    parser.add_argument('--effects', metavar='NAMES',
                        help='comma-separated candidates (default: the whole catalog: '
                             f'{",".join(EFFECTS)})')
    parser.add_argument('--tracker-noise', type=finite_float, metavar='M',
                        help='per-axis tracker sigma [m], used only when the data hold no '
                             'replicate samples to estimate the noise floor from')
    parser.add_argument('--write-unexplained', action='store_true',
                        help='write params_updated.yaml even when the verdict is "not '
                             'explained" (the selected effects may be stand-ins)')


def verdict_dict(judgement):
    """Return the ``verdict`` entry of report.json from a ``Judgement``."""
    out = {'explained': judgement.explained, 'excess_m': judgement.excess_m,
           'where': list(judgement.where), 'reason': judgement.reason}
    if judgement.verdict is not Verdict.FLOOR_UNKNOWN:
        out['excess_limit_m'] = judgement.excess_limit_m
    if judgement.stand_in is not None:
        out['stand_in'] = judgement.stand_in
    if judgement.indistinguishable is not None:
        out['indistinguishable'] = judgement.indistinguishable
    return out


def report_dict(result):
    """Return the report (report.json, CONTRACT.md keys) of a ``Discovery``."""
    selected = []
    for effect in result.selected_effects:
        entry = dataclasses.asdict(effect)
        for optional in ('bound_note', 'tendon'):
            if entry[optional] is None:
                del entry[optional]
        selected.append(entry)
    typed = {'baseline': dataclasses.asdict(result.baseline_scores),
             'selected_effects': selected,
             'after': dataclasses.asdict(result.after_scores),
             'noise_floor_m': result.noise_floor_m}
    report = {}
    for key, value in result.details.items():     # the order report.json always had
        if key == 'noise':
            report.update(typed, noise=value, explained=result.judgement.explained,
                          verdict=verdict_dict(result.judgement))
        else:
            report[key] = value
    return report


def run(args):
    """Read the bag, discover, write report.json, report.md, params_updated.yaml, plots."""
    check_output(args.out, [args.bag])
    params = params_from(args)
    effects = [name.strip() for name in args.effects.split(',')] if args.effects else None
    if args.tracker_noise is not None and not args.tracker_noise > 0:
        raise ValueError(f'--tracker-noise must be > 0, got {args.tracker_noise!r}')
    if params.spatial:
        from softarm_model.commands import static_cases
        recording, _ = static_cases.read(args.bag, params, args.salvage)
        if static_cases.applies(params, recording):
            set_stage('screening effects leave-one-case-out on the '
                      f'{static_cases.unit(recording)}')
            return static_cases.discover(args, params, effects)
    set_stage('reading the bag')
    recording, account = read_recording(args.bag, salvage=args.salvage,
                                        tendon_names=arm_params(params).tendon_names)
    set_stage('fitting the effect catalog on held-out blocks')
    result = discover(recording, params, folds=args.folds, max_effects=args.max_effects,
                      tracker_noise=args.tracker_noise, effects=effects)
    report = report_dict(result)
    report['bag'] = args.bag
    report['params_file'] = args.params
    report['messages'] = robust.add_to_account(account, TRACKER, report.pop('rejected'))
    os.makedirs(args.out, exist_ok=True)
    updated = os.path.join(args.out, 'params_updated.yaml')
    if report['explained'] or args.write_unexplained:
        save_params(arm_params(result.params), updated, extra=node_extras(args.params))
        report['params_updated'] = updated
    else:
        if os.path.exists(updated):
            os.remove(updated)     # a stale file from an earlier run would mislead
        report['params_updated'] = None
        report['params_updated_note'] = ('not written: the verdict is "not explained" '
                                         '(--write-unexplained writes it anyway)')
    if getattr(result.params, 'registered', False):
        report['tracker_registration_note'] = (
            'tracker_registration is a property of the tracker frame, not of the arm: it is '
            'not in params_updated.yaml; re-register the tracker (or transform its poses)')
    set_stage('writing the report and plots')
    plots = []
    if not args.no_plots:
        from softarm_model.plots import discover as plots_discover
        plots = plots_discover.plot_all(result, args.out)
    report['plots'] = [os.path.basename(p) for p in plots]
    write_atomic(os.path.join(args.out, 'report.json'), json_text(report, indent=1) + '\n')
    write_atomic(os.path.join(args.out, 'report.md'), markdown(report))
    print_summary(report)
    return 0


def _named(entry):
    """Return an effect entry's name, with its tendon for a per-tendon effect."""
    return f'{entry["name"]} ({entry["tendon"]})' if entry.get('tendon') else entry['name']


def _mm(value, digits=2):
    return '-' if value is None else f'{value * 1e3:.{digits}f}'


def _mrad(value):
    return '-' if value is None else f'{value * 1e3:.1f} mrad'


def _pct(value, length):
    return '-' if value is None else f'{100 * value / length:.2f}'


def _num(value, digits=3):
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if abs(value) == float('inf'):
        return 'inf'
    return f'{value:.{digits}g}'


def _label(report):
    return 'SYNTHETIC data' if report['synthetic'] else 'MEASURED data'


def print_summary(report, stream=None):
    """Print the before/after figures, the selected effects and the verdict."""
    stream = stream or sys.stdout
    base, after = report['baseline'], report['after']
    print(f'{_label(report)}: {report["samples"]} tracker poses, {report["holds"]} holds, '
          f'{report["folds"]} held-out blocks', file=stream)
    print(f'noise floor {_mm(report["noise_floor_m"])} mm ({report["noise"]["method"]})',
          file=stream)
    print(f'baseline  RMSE {_mm(base["rmse_m"])} mm, held-out {_mm(base["heldout_rmse_m"])} mm,'
          f' max {_mm(base["max_m"])} mm', file=stream)
    for effect in report['selected_effects']:
        parts = [f'{name} = {value:.6g} (95% CI {effect["ci95"][name][0]:.6g} .. '
                 f'{effect["ci95"][name][1]:.6g})' for name, value in effect['parameters'].items()]
        bound = ' [at/near a search bound]' if effect.get('near_bound') else ''
        print(f'added {_named(effect)}: {", ".join(parts)}{bound}', file=stream)
    if not report['selected_effects']:
        print('no effect claimed', file=stream)
    print(f'after     RMSE {_mm(after["rmse_m"])} mm, held-out {_mm(after["heldout_rmse_m"])} mm',
          file=stream)
    print(f'explained: {str(report["explained"]).lower()} ({report["verdict"]["reason"]})',
          file=stream)
    if report['verdict'].get('stand_in'):
        print(f'warning: {report["verdict"]["stand_in"]["note"]}', file=stream)
    if report['verdict'].get('indistinguishable'):
        print(f'warning: {report["verdict"]["indistinguishable"]["note"]}', file=stream)
    faults = report.get('tracker_faults') or {}
    if faults.get('outliers') or faults.get('duplicates') or faults.get('dropouts'):
        print(f'tracker faults: {faults["outliers"]} outlier, {faults["duplicates"]} duplicate '
              f'samples rejected; {len(faults["dropouts"])} dropouts '
              f'({faults["dropout_s"]:.1f} s)', file=stream)
    if report.get('params_updated') is None:
        print(f'params_updated.yaml {report["params_updated_note"]}', file=stream)


def markdown(report):
    """Return report.md: before/after, the evidence for the choice, the diagnostics."""
    length = report.get('length_m') or 0.15
    base, after = report['baseline'], report['after']
    lines = [f'# softarm discover: {_label(report)}', '']
    if report['synthetic']:
        lines += ['**SYNTHETIC data** (made by a simulator, not measured).', '']
    if report.get('description'):
        lines += [f'Recording: {report["description"]}', '']
    lines += [f'{report["samples"]} tracker poses, {report["holds"]} static holds, '
              f'{report["folds"]} contiguous held-out blocks, noise floor '
              f'{_mm(report["noise_floor_m"])} mm ({report["noise"]["method"]}).', '',
              '## Before and after', '',
              '| model | RMSE [mm] | RMSE [% L] | held-out RMSE [mm] | held-out [% L] | '
              'max [mm] |', '|---|---|---|---|---|---|',
              f'| baseline (given params) | {_mm(base["rmse_m"])} | '
              f'{_pct(base["rmse_m"], length)} | {_mm(base["heldout_rmse_m"])} | '
              f'{_pct(base["heldout_rmse_m"], length)} | {_mm(base["max_m"])} |',
              f'| after (selected effects) | {_mm(after["rmse_m"])} | '
              f'{_pct(after["rmse_m"], length)} | {_mm(after["heldout_rmse_m"])} | '
              f'{_pct(after["heldout_rmse_m"], length)} | {_mm(after["max_m"])} |',
              f'| noise floor | {_mm(report["noise_floor_m"])} | '
              f'{_pct(report["noise_floor_m"], length)} | | | |', '',
              'The analysis predicts from denoised tensions (errors in variables, see '
              'docs/discover.md). With the tensions as recorded, as `softarm replay` predicts: '
              f'baseline RMSE {_mm(report["replay"]["baseline_rmse_m"])} mm, after '
              f'{_mm(report["replay"]["after_rmse_m"])} mm.', '']
    markers = report.get('markers')
    if markers:
        heads = ' | '.join(f'X = {x * 1e3:.0f} mm' for x in markers['arc_positions_m'])
        lines += ['Flange markers (shape along the arm), RMS per marker [mm]:', '',
                  f'| model | {heads} |', '|---|' + '---|' * markers['markers']]
        for name in ('baseline', 'after'):
            lines.append(f'| {name} | ' + ' | '.join(
                _mm(v) for v in markers[name]['per_marker_rms_m']) + ' |')
        lines.append('')
    lines += ['## Selected effects', '']
    if report['selected_effects']:
        lines += ['| effect | parameter | value | 95 % interval |', '|---|---|---|---|']
        for e in report['selected_effects']:
            for name, value in e['parameters'].items():
                lo, hi = e['ci95'][name]
                bound = ' (at/near its search bound)' if name in e.get('near_bound', []) \
                    else ''
                lines.append(f'| {_named(e)} | {name} | {value:.6g}{bound} | '
                             f'{lo:.6g} .. {hi:.6g} |')
        lines.append('')
    else:
        lines += ['None: no candidate met the claim rule.', '']
    verdict = report['verdict']
    lines += ['## Verdict', '', f'**explained: {str(report["explained"]).lower()}**: '
              f'{verdict["reason"]}.', '']
    if verdict.get('stand_in'):
        lines += [f'Warning: {verdict["stand_in"]["note"]}. `params_updated.yaml` is '
                  'written only with `--write-unexplained`.', '']
    if verdict.get('indistinguishable'):
        lines += [f'Warning: {verdict["indistinguishable"]["note"]}.', '']
    if verdict.get('excess_m') is not None:
        lines += [f'Held-out excess over the noise floor after the update: '
                  f'{_mm(verdict["excess_m"], 3)} mm (limit {_mm(verdict["excess_limit_m"], 3)}'
                  ' mm).', '']
    lines += _evidence(report)
    lines += _diagnostics(report)
    if report.get('plots'):
        lines += ['## Plots', ''] + [f'![{p}]({p})' for p in report['plots']] + ['']
    return '\n'.join(lines) + '\n'


def _evidence(report):
    lines = ['## Evidence for the choice', '',
             'Each candidate is fitted on all data and refitted without each held-out block; '
             '"removed" is the systematic RMS its held-out predictions remove, "needed" what '
             'the claim rule asks for. A claim needs all four checks: material, folds, paired '
             '(per-hold z of the held-out gain), BIC (effective sample size).', '']
    stages = [report['candidates']] + report.get('later_stages', [])
    for i, stage in enumerate(stages):
        if i:
            lines += [f'Stage {i + 1}: candidates added to the stage-{i} model.', '']
        lines += ['| candidate | value | 95 % interval | held-out [mm] | removed [mm] | '
                  'needed [mm] | folds | paired z | dBIC | claim |',
                  '|---|---|---|---|---|---|---|---|---|---|']
        notes = []
        for c in stage:
            if not c['identifiable'] or 'screened_rms_m' in c:
                lines.append(f'| {_named(c)} | - | - | - | - | - | - | - | - | '
                             f'{"screened out" if c["identifiable"] else "unidentifiable"} |')
                notes.append(f'- {_named(c)}: {c["note"]}.')
                continue
            value = '; '.join(f'{k} {v:.4g}' if len(c['parameters']) > 1 else f'{v:.4g}'
                              for k, v in c['parameters'].items())
            interval = '; '.join(f'{a:.4g} .. {b:.4g}' for a, b in c['ci95'].values())
            checks = ', '.join(k for k, ok in c['checks'].items() if not ok)
            claim = 'yes' if c['claimable'] else f'no ({checks})'
            if c.get('selected'):
                claim = '**selected**'
            lines.append(f'| {_named(c)} | {value} | {interval} | '
                         f'{_mm(c["heldout_rmse_m"], 3)} | {_mm(c["removed_rms_m"], 3)} | '
                         f'{_mm(c["needed_rms_m"], 3)} | {c["folds_improved"]}/{c["folds"]} | '
                         f'{_num(c["paired_z"])} | {_num(c["delta_bic"], 4)} | {claim} |')
            for other in c.get('ambiguous_with') or []:
                notes.append(f'- ambiguous: {other["name"]} explains the data about as well '
                             f'as {c["name"]} (paired z {_num(other["paired_z"])}, worse by '
                             f'{_mm(other["worse_rms_m"], 3)} mm RMS).')
            for other in c.get('confounded_with') or []:
                if other['name'] > c['name']:
                    notes.append(f'- confounded: {c["name"]} and {other["name"]} move the '
                                 f'predictions almost alike here (cos {other["cos"]:.3f}).')
            if c.get('at_bound'):
                notes.append(f'- {c["name"]}: the fit sits at a bound of its plausible range; '
                             'its interval is not meaningful.')
        lines += [''] + notes + ([''] if notes else [])
    return lines


def _diagnostics(report):
    lines = ['## Diagnostics of the residual', '',
             'Amplitude: RMS of the structure the test finds, noise removed. A structure is '
             'flagged when it is material and significant.', '',
             '| test | baseline [mm] | z | after [mm] | z | flagged after | signature |',
             '|---|---|---|---|---|---|---|']
    base, after = report['diagnostics']['baseline'], report['diagnostics']['after']
    untestable = []
    for name, b in base.items():
        a = after.get(name, {})
        if 'amplitude_rad' in b:
            lines.append(f'| {name} | {_mrad(b.get("amplitude_rad"))} | {_num(b.get("z"))} | '
                         f'{_mrad(a.get("amplitude_rad"))} | {_num(a.get("z"))} | '
                         f'{"yes" if a.get("structure") else "no"} | {b["signature"]} |')
            continue
        if not b.get('testable', True):
            untestable.append(f'- {name}: not testable here ({b.get("note", "no data")}); '
                              f'it would show: {b["signature"]}.')
        lines.append(f'| {name} | {_mm(b.get("amplitude_m"), 3)} | {_num(b.get("z"))} | '
                     f'{_mm(a.get("amplitude_m"), 3)} | {_num(a.get("z"))} | '
                     f'{"yes" if a.get("structure") else "no"} | {b["signature"]} |')
    lines.append('')
    if untestable:
        lines += ['What these data cannot show:', ''] + untestable + ['']
    return lines
