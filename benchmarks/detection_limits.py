"""
Detection limits, false positives, interval coverage and out-of-catalog verdicts of discover.

Everything runs on SYNTHETIC recordings from analysis.simulate; discover is never told what
is in them. Sections:

1. detection: each catalog effect at a ladder of magnitudes, several seeds, on the standard
   recording (single-tendon sweep 0.3-10.5 N, 7 levels up and down, 3 s holds, 1 s ramps,
   52 s, tracker 0.5 mm at 50 Hz, tensions 0.03 N at 100 Hz). The detection limit is the
   smallest magnitude found in every seed at it and at every larger one.
2. clean: recordings of the paper's arm with no effect, over profiles and noise levels.
3. coverage: how often the 95 % interval holds the true value (20 seeds per effect).
4. outside: effects outside the catalog; discover must not call them explained.
5. controller: recordings like a controller's (2 minutes, both tendons active): antagonistic
   staircases and smooth band-limited trajectories without holds, tracker 0.7 mm at 50 Hz,
   tensions 0.04 N at 100 Hz, 1 ms jitter; each catalog effect (tracker_registration too) at
   a small and a moderate magnitude; clean recordings with and without tracker faults (1 %
   spikes of 5-30 mm, 2 s dropouts, 1 % duplicates); creep outside the catalog; the time
   of the whole command on one such bag; interval coverage over seeds at the moderate
   magnitude (section ``controller_coverage``, also run alone).
6. controller3d: section 5 on the 3-tendon arm (config/i_support_3t.yaml), with the tension
   profiles ``softarm simulate --params config/i_support_3t.yaml --profile
   antagonistic|controller --pretension 1 --high 8 --steps 5 --duration 120`` builds (the
   CLI's own ``profile_from``): each candidate of the 3-D catalog (per-tendon effects on
   tendon_2 (bias) and tendon_3 (gain)) at a small and a moderate magnitude; clean
   recordings with and without tracker faults; a misplaced tendon_2 angle (0.15 rad) outside
   the catalog (``creep`` takes two tendons only); the whole command's time on a 2-minute
   planar and 3-D bag side by side; interval coverage (section ``controller3d_coverage``,
   ``--coverage-seeds``). Neither is in the default list.

Prints markdown tables (docs/discover.md quotes them). Single process. Run:

    .venv/bin/python benchmarks/detection_limits.py [--seeds 5] [--json FILE] [--quick]
        [--sections detection,clean,coverage,outside,controller,controller_coverage,
                    controller3d,controller3d_coverage] [--coverage-seeds N]
"""
import argparse
import dataclasses
import json
import os
import time

import numpy as np

from softarm_model.analysis.discover import discover
from softarm_model.analysis.discover.report import entry_label
from softarm_model.analysis.simulate import (add_faults, antagonistic_profile, controller_profile,
                                             creep, Faults, hold_profile, Noise, out_of_plane,
                                             simulate, sweep_levels, tracker_rotation)
from softarm_model.commands.common import Progress, stage
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams, EFFECTS, effects, load_params

PAPER = ArmParams()
LADDER = {
    'tendon_friction': [0.01, 0.015, 0.02, 0.03, 0.05, 0.08],
    'tip_payload': [0.001, 0.0015, 0.002, 0.003, 0.005, 0.008],
    'sensor_offset': [0.0002, 0.0003, 0.0005, 0.0008, 0.0013, 0.002],
    'base_tilt': [0.005, 0.0075, 0.01, 0.015, 0.025, 0.04],
    'time_offset': [0.02, 0.03, 0.05, 0.075, 0.12, 0.2],
    'tension_offset': [0.1, 0.15, 0.25, 0.4, 0.6, 1.0],
    'stiffness_scale': [1.005, 1.0075, 1.01, 1.015, 1.025, 1.04],
}
COVERAGE_AT = {'tendon_friction': 0.08, 'tip_payload': 0.01, 'sensor_offset': 0.002,
               'base_tilt': 0.04, 'time_offset': 0.12, 'tension_offset': 0.6,
               'stiffness_scale': 1.05}
NOISES = {
    'low (0.3 mm, 100 Hz; 0.02 N)': Noise(tension_n=0.02, tracker_m=0.0003,
                                          tracker_rate_hz=100.0),
    'default (0.5 mm, 50 Hz; 0.03 N)': Noise(),
    'high (1 mm, 20 Hz; 0.05 N, 2 ms jitter)': Noise(tension_n=0.05, tracker_m=0.001,
                                                     tracker_rate_hz=20.0, jitter_s=0.002),
}


def profile(kind):
    """Return (stamps, tensions) of a named tension profile."""
    if kind == 'standard':
        return hold_profile(sweep_levels(0.3, 10.5, 7), hold_s=3.0, ramp_s=1.0)
    if kind == 'fast':
        return hold_profile(sweep_levels(0.3, 10.5, 7), hold_s=2.0, ramp_s=0.4)
    if kind == 'antagonistic':
        one = np.array([0.3, 3.0, 6.0, 9.0, 6.0, 3.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3])
        two = np.array([0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 3.0, 6.0, 9.0, 6.0, 3.0, 0.3])
        return hold_profile(one, hold_s=3.0, ramp_s=1.0, second=two)
    if kind == 'sine':
        t = np.arange(0.0, 60.0, 0.005)
        return t, np.stack([5.5 + 5.0 * np.sin(2 * np.pi * t / 12.0), np.zeros_like(t)], 1)
    raise ValueError(kind)


RUNS = []      # discover runs so far, for the status line


def run(truth, kind, noise, seed, disturbance=None, post=None, **options):
    """Simulate one SYNTHETIC recording and discover on it; return the report."""
    RUNS.append(kind)
    stage(f'discover run {len(RUNS)} ({kind} recording, seed {seed})')
    rec = simulate(truth, *profile(kind), noise=noise, seed=seed, tip_disturbance=disturbance)
    if post is not None:
        rec = post(rec)
    return report_dict(discover(rec, PAPER, **options))


def detection(seeds):
    """Section 1: found fraction per effect and magnitude; the detection limit."""
    rows, limits = [], {}
    for name, ladder in LADDER.items():
        found_all = []
        for value in ladder:
            found = exact = covered = 0
            ratio, excess = [], []
            for seed in range(seeds):
                report = run(EFFECTS[name].apply(PAPER, value), 'standard', Noise(), 100 + seed)
                names = [e['name'] for e in report['selected_effects']]
                if names[:1] == [name]:
                    found += 1
                    exact += names == [name]
                    part = EFFECTS[name].components[0]
                    lo, hi = report['selected_effects'][0]['ci95'][part.parameter]
                    covered += lo <= value <= hi
                floor = report['noise_floor_m']
                ratio.append(report['after']['heldout_rmse_m'] / floor)
                excess.append(np.sqrt(max(report['baseline']['heldout_rmse_m'] ** 2 -
                                          floor ** 2, 0.0)))
            found_all.append(found == seeds)
            rows.append((name, value, found, exact, covered, seeds, float(np.mean(ratio)),
                         float(np.mean(excess))))
        limit = None
        for i, value in enumerate(ladder):
            if all(found_all[i:]):
                limit = value
                break
        limits[name] = limit
    return rows, limits


def clean(seeds):
    """Section 2: claims and verdicts on clean recordings over profiles and noise."""
    rows = []
    for kind in ('standard', 'antagonistic', 'fast', 'sine'):
        for label, noise in NOISES.items():
            claimed, explained = [], 0
            for seed in range(seeds):
                report = run(PAPER, kind, noise, 300 + seed)
                claimed += [e['name'] for e in report['selected_effects']]
                explained += report['explained']
            rows.append((kind, label, seeds, claimed, explained))
    return rows


def coverage(seeds):
    """Section 3: interval coverage at a moderate magnitude (only that candidate fitted)."""
    rows = []
    for name, value in COVERAGE_AT.items():
        estimates, inside, widths = [], 0, []
        for seed in range(seeds):
            report = run(EFFECTS[name].apply(PAPER, value), 'standard', Noise(), 500 + seed,
                         effects=[name], max_effects=1)
            candidate = report['candidates'][0]
            parameter = EFFECTS[name].components[0].parameter
            lo, hi = candidate['ci95'][parameter]
            estimates.append(candidate['parameters'][parameter])
            inside += lo <= value <= hi
            widths.append((hi - lo) / 2)
        rows.append((name, value, inside, seeds, float(np.std(estimates, ddof=1)),
                     float(np.mean(widths)) / 1.96, float(np.mean(estimates)) - value))
    return rows


def outside(seeds):
    """Section 4: effects outside the catalog must not be called explained."""
    cases = {
        'creep 3 %, tau 2 s': {'disturbance': creep(PAPER, 0.03, 2.0)},
        'creep 6 %, tau 2 s': {'disturbance': creep(PAPER, 0.06, 2.0)},
        'out-of-plane z = 0.02 y': {'post': lambda r: out_of_plane(r, 0.02)},
        'out-of-plane z = 0.05 y': {'post': lambda r: out_of_plane(r, 0.05)},
        'tracker frame turned 0.5 deg': {'disturbance': tracker_rotation(np.radians(0.5))},
        'tracker frame turned 1 deg': {'disturbance': tracker_rotation(np.radians(1.0))},
    }
    rows = []
    for label, extra in cases.items():
        explained, claims, where = 0, [], set()
        for seed in range(seeds):
            report = run(PAPER, 'standard', Noise(), 700 + seed, **extra)
            explained += report['explained']
            claims.append('+'.join(e['name'] for e in report['selected_effects']) or 'none')
            where.update(report['verdict']['where'])
        rows.append((label, seeds, explained, claims, sorted(where)))
    return rows


CONTROLLER_NOISE = Noise(tracker_m=0.0007, tension_n=0.04, jitter_s=0.001)
CONTROLLER_FAULTS = Faults(outliers=0.01, dropout_s=2.0, duplicates=0.01)
# Per effect: (small, moderate[, large]) magnitudes; tracker_registration as (angle, dx, dy).
CONTROLLER_LADDER = {
    'tendon_friction': (0.03, 0.1),
    'tip_payload': (0.003, 0.01),
    'sensor_offset': (0.0005, 0.002),
    'base_tilt': (0.02, 0.04),
    'time_offset': (0.03, 0.1),
    'tension_offset': (0.25, 0.6, 1.0),
    'stiffness_scale': (1.01, 1.05),
    'tracker_registration': ((0.01, 0.001, -0.0005), (0.05, 0.003, -0.002)),
}


# Not found at the moderate magnitude on these profiles (docs/discover.md): no coverage row.
COVERAGE_SKIP = ('tension_offset',)


def controller_profiles(kind, seed):
    """Return (stamps, tensions) of a 2-minute controller-like recording."""
    if kind == 'antagonistic':   # 2 x (4 up + 4 down) levels, 4.5 s holds, 1.5 s ramps
        return antagonistic_profile(high=8.0, pretension=1.0, steps=4, hold_s=4.5, ramp_s=1.5)
    return controller_profile(120.0, low=1.0, high=8.0, seed=seed)


def controller_run(truth, kind, seed, faults=None, disturbance=None):
    """Simulate one 2-minute controller-like recording and discover on it."""
    rec = simulate(truth, *controller_profiles(kind, seed), noise=CONTROLLER_NOISE,
                   seed=seed, tip_disturbance=disturbance)
    if faults is not None:
        rec = add_faults(rec, faults, seed=seed)
    return report_dict(discover(rec, PAPER))


def _values(value):
    return tuple(np.atleast_1d(value).tolist())


def controller_coverage(seeds, show=None):
    """
    Section 5d: 95 % interval coverage at the moderate magnitude, per parameter.

    Only the true effect is fitted (as in section 3), so the interval is judged apart from
    the selection; the selected model's one-sided interval is used when it is claimed.
    """
    rows = []
    for kind in ('antagonistic', 'controller'):
        for name, ladder in CONTROLLER_LADDER.items():
            if name in COVERAGE_SKIP:
                continue
            effect = EFFECTS[name]
            value = ladder[1]
            true = dict(zip([p.parameter for p in effect.components], _values(value)))
            reports = [report_dict(discover(
                simulate(effect.apply(PAPER, value), *controller_profiles(kind, 1100 + seed),
                         noise=CONTROLLER_NOISE, seed=1100 + seed),
                PAPER, effects=[name], max_effects=1)) for seed in range(seeds)]
            for row in _coverage_rows(kind, name, true, reports):
                rows.append(row)
                if show:
                    show(row)
    return rows


def controller_detection(seeds, show=None):
    """Section 5a: each effect at two magnitudes on both profiles (``show`` each row)."""
    rows = []
    for kind in ('antagonistic', 'controller'):
        for name, ladder in CONTROLLER_LADDER.items():
            effect = EFFECTS[name]
            parts = list(zip([p.parameter for p in effect.components], _values(effect.null)))
            for value in ladder:
                truth = effect.apply(PAPER, value)
                true = dict(zip([p for p, _ in parts], _values(value)))
                hits = np.zeros(4, int)     # right, named, within, covered
                ratio, seconds = [], []
                for seed in range(seeds):
                    report = controller_run(truth, kind, 900 + seed)
                    seconds.append(report['seconds'])
                    ratio.append(report['after']['heldout_rmse_m'] / report['noise_floor_m'])
                    hits += _judge(report, name, true, parts)[1]
                right, named, within, covered = (int(h) for h in hits)
                rows.append((kind, name, value, right, named, within, covered, seeds,
                             float(np.max(ratio)), float(np.max(seconds))))
                if show:
                    show(rows[-1])
    return rows


def controller_clean(seeds, show=None):
    """Section 5b: clean recordings with and without tracker faults; creep outside."""
    rows = []
    for kind in ('antagonistic', 'controller'):
        for label, faults, disturbance in (
                ('clean', None, None), ('clean + tracker faults', CONTROLLER_FAULTS, None),
                ('creep 6 %, tau 2 s (outside)', None, creep(PAPER, 0.06, 2.0)),
                ('creep 6 % + tracker faults', CONTROLLER_FAULTS, creep(PAPER, 0.06, 2.0))):
            claimed, explained, floors, outliers = [], 0, [], []
            for seed in range(seeds):
                report = controller_run(PAPER, kind, 950 + seed, faults, disturbance)
                claimed.append('+'.join(e['name'] for e in report['selected_effects'])
                               or 'none')
                explained += report['explained']
                floors.append(report['noise_floor_m'])
                outliers.append(report['tracker_faults']['outliers'])
            rows.append((kind, label, seeds, claimed, explained, float(np.mean(floors)),
                         int(np.sum(outliers))))
            if show:
                show(rows[-1])
    return rows


def controller_command_time(params_file=None):
    """
    Section 5c: the whole command (fresh process, with plots) on one faulty bag.

    ``params_file`` (e.g. config/i_support_3t.yaml) is passed to both commands as ``--params``.
    """
    import subprocess
    import sys
    import tempfile
    extra = ['--params', params_file] if params_file else []
    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, 'bag')
        run_cli = [sys.executable, '-m', 'softarm_model.cli']
        subprocess.run(run_cli + ['simulate'] + extra +
                       ['--profile', 'controller', '--duration', '120',
                        '--effect', 'tendon_friction=0.1', '--outliers', '0.01',
                        '--dropout', '2', '--duplicates', '0.01', '--out', bag],
                       check=True, capture_output=True)
        started = time.perf_counter()
        subprocess.run(run_cli + ['discover', bag] + extra + ['--out', os.path.join(tmp, 'd')],
                       check=True, capture_output=True)
        return time.perf_counter() - started


def print_controller(out, seeds):
    """Run and print section 5."""
    def detection_row(row):
        kind, name, value, right, named, within, covered, n, ratio, secs = row
        shown = ', '.join(f'{v:g}' for v in _values(value))
        print(f'| {kind} | {name} | {shown} | {right}/{n} | {named}/{n} | {within}/{n} | '
              f'{covered}/{n} | {ratio:.3f} | {secs:.1f} |', flush=True)

    def clean_row(row):
        kind, label, n, claimed, explained, floor, outliers = row
        print(f'| {kind} | {label} | {n} | {", ".join(claimed)} | {explained}/{n} | '
              f'{floor * 1e3:.3f} | {outliers} |', flush=True)

    print_table_head('Controller-like recordings: no effect, tracker faults, outside the '
                     'catalog', '| profile | recording | n | effects claimed | explained | '
                     'mean floor [mm] | outliers rejected |')
    out['controller_clean'] = controller_clean(seeds, clean_row)
    print_table_head('Controller-like recordings: detection (2 minutes, both tendons)',
                     '| profile | effect | magnitude | right effect set | right set or named '
                     'indistinguishable | each parameter within 30 % | truth in every 95 % '
                     'CI | worst held-out after / floor | worst analysis [s] |')
    out['controller_detection'] = controller_detection(seeds, detection_row)
    seconds = controller_command_time()
    out['controller_command_s'] = seconds
    print(f'\nsoftarm discover on a 2-minute controller bag with faults (fresh process, with '
          f'plots): {seconds:.1f} s (target 20 s)')


def _print_coverage_row(cells):
    """Print one row of a coverage table (``_coverage_rows``)."""
    kind, name, parameter, true, found, inside, n, sd, half, bias = cells
    print(f'| {kind} | {name} | {parameter} = {true:g} | {found}/{n} | {inside}/{n} | '
          f'{sd:.3g} | {half:.3g} | {bias:+.2g} |', flush=True)


def print_controller_coverage(out, seeds):
    """Run and print section 5d."""
    print_table_head('Controller-like recordings: 95 % interval coverage (moderate '
                     'magnitude)', '| profile | effect | true value | claimed | truth inside | '
                     'SD of estimates | mean CI half-width / 1.96 | mean bias |')
    out['controller_coverage'] = controller_coverage(seeds, _print_coverage_row)


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARM3D_FILE = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
ARM3D = load_params(ARM3D_FILE)
# Per catalog label of the 3-D arm: (small, moderate). From the tip motion each causes on the
# 2-minute controller profile (noise-free RMS of the tip change): moderate moves the tip by
# 2-3 mm RMS, small by 0.2-0.6 mm (the floor is ~1.2 mm per sample over ~6000 samples).
# 1 mm RMS takes: mu 0.12, payload 15 g, sensor offset 1 mm, tilt 0.055 rad per angle, clock
# 16 ms, lag tau 0.05 s, EI x 1.05, tendon_2 bias 0.1 N, tendon_3 gain 1.022, registration
# 0.007 rad about z or y (0.045 rad about the arm's axis x), 1 mm shift. A common tension
# offset hardly bends a symmetric 3-tendon arm (1 N: 0.19 mm RMS), so it gets the largest
# plausible values instead. base_tilt: (angle_rad, angle_y_rad); tracker_registration:
# (angle_rad, dx_m, dy_m, angle_x_rad, angle_y_rad, dz_m).
CONTROLLER3D_LADDER = {
    'tendon_friction': (0.03, 0.2),
    'tip_payload': (0.005, 0.04),
    'sensor_offset': (0.0005, 0.003),
    'base_tilt': ((0.02, -0.02), (0.08, -0.08)),
    'time_offset': (0.01, 0.05),
    'viscoelastic_lag': (0.05, 0.2),
    'tension_offset': (0.4, 1.0),
    'stiffness_scale': (1.02, 1.12),
    'tracker_registration': ((0.003, 0.0005, -0.0005, 0.01, -0.003, 0.0005),
                             (0.02, 0.002, -0.002, 0.05, -0.02, 0.002)),
    'tendon_bias.tendon_2': (0.05, 0.3),
    'tendon_gain.tendon_3': (1.01, 1.06),
}
MISPLACED_ANGLE_RAD = 0.15     # tendon_2 routed this far off its nominal angle (outside)
PROFILES3D = ['antagonistic', 'controller']   # --profiles picks some (to split a long run)


def controller3d_profiles(kind, seed):
    """Return (stamps, tensions) of a 2-minute 3-tendon recording, built as the CLI does."""
    from softarm_model.commands import simulate as simulate_command
    parser = argparse.ArgumentParser()
    simulate_command.add_arguments(parser)
    args = parser.parse_args(['--profile', kind, '--pretension', '1', '--high', '8',
                              '--steps', '5', '--duration', '120', '--seed', str(seed)])
    profile, _ = simulate_command.profile_from(args, ARM3D.tendon_names)
    return profile


def candidate3d(name):
    """Return the 3-D catalog candidate labelled ``name``."""
    found, = effects.catalog(ARM3D, [name])
    return found


def parts3d(effect):
    """Return [(name in the report entry, null)] of the 3-D arm's parts of ``effect``."""
    return [(effects.quantity(p), p.null)
            for p in effects.parts_of(effect, ARM3D)]


def misplaced_tendon(params, tendon='tendon_2', by=MISPLACED_ANGLE_RAD):
    """Return ``params`` with ``tendon`` routed ``by`` rad off its angle (outside the catalog)."""
    return params.replace(tendons=tuple(
        dataclasses.replace(t, angle=t.angle + by) if t.name == tendon else t
        for t in params.tendons))


def _judge(report, name, true, parts):
    """
    Score one detection run against the truth ``true`` ({parameter: value}) of ``name``.

    ``parts``: [(parameter, null)]. Return (the selected labels, (right effect set, right
    set or the truth named indistinguishable, each parameter within 30 %, the truth in
    every 95 % interval)), each 0 or 1.
    """
    names = [entry_label(e) for e in report['selected_effects']]
    alike = report['verdict'].get('indistinguishable') or {}
    named = names == [name] or \
        [name] in [a['effects'] for a in alike.get('alternatives', [])]
    if names != [name]:
        return names, (0, int(named), 0, 0)
    sel = report['selected_effects'][0]
    within = all(abs(sel['parameters'][p] - true[p]) <= 0.3 * abs(true[p] - null)
                 for p, null in parts)
    covered = all(sel['ci95'][p][0] <= true[p] <= sel['ci95'][p][1] for p, _ in parts)
    return names, (1, 1, int(within), int(covered))


def _coverage_rows(kind, name, true, reports):
    """
    Return the coverage table's rows of one effect's ``reports`` (one per seed).

    Per parameter of ``true``: claimed, truth inside, SD, mean half width / 1.96, bias. The
    estimate is the selected one, else the (only) candidate's.
    """
    seeds = len(reports)
    found = sum(bool(r['selected_effects']) for r in reports)
    got = {p: [] for p in true}
    for report in reports:
        chosen = report['selected_effects'] or report['candidates']
        for p in true:
            got[p].append((chosen[0]['parameters'][p], *chosen[0]['ci95'][p]))
    rows = []
    for p, t in true.items():
        est = np.array(got[p])
        inside = int(np.sum((est[:, 1] <= t) & (t <= est[:, 2])))
        rows.append((kind, name, p, t, found, inside, seeds,
                     float(np.std(est[:, 0], ddof=1)) if seeds > 1 else float('nan'),
                     float(np.mean(est[:, 2] - est[:, 1])) / 2 / 1.96,
                     float(np.mean(est[:, 0])) - t))
    return rows


def best_candidate(report):
    """Return the selected model, else the identifiable first-stage candidate fitting best."""
    if report['selected_effects']:
        return '+'.join(entry_label(e) for e in report['selected_effects'])
    fitted = [c for c in report['candidates'] if c.get('identifiable') and
              c.get('heldout_rmse_m') is not None]
    if not fitted:
        return 'none'
    best = min(fitted, key=lambda c: c['heldout_rmse_m'])
    return f"{entry_label(best)} ({best['heldout_rmse_m'] * 1e3:.2f} mm)"


RUNS3D = []


def controller3d_run(truth, kind, seed, faults=None, **options):
    """Simulate one 2-minute 3-tendon recording and discover on it with the nominal arm."""
    RUNS3D.append(kind)
    stage(f'3-D discover run {len(RUNS3D)} ({kind} recording, seed {seed})')
    rec = simulate(truth, *controller3d_profiles(kind, seed), noise=CONTROLLER_NOISE,
                   seed=seed)
    if faults is not None:
        rec = add_faults(rec, faults, seed=seed)
    return report_dict(discover(rec, ARM3D, **options))


def controller3d_detection(seeds, show=None):
    """Section 6a: each 3-D candidate at two magnitudes on both profiles."""
    rows = []
    for kind in PROFILES3D:
        for name, ladder in CONTROLLER3D_LADDER.items():
            effect = candidate3d(name)
            parts = parts3d(effect)
            for value in ladder:
                truth = effect.apply(ARM3D, value)
                true = dict(zip([p for p, _ in parts], _values(value)))
                hits = np.zeros(4, int)     # right, named, within, covered
                ratio, seconds, claims = [], [], []
                for seed in range(seeds):
                    report = controller3d_run(truth, kind, 900 + seed)
                    seconds.append(report['seconds'])
                    ratio.append(report['after']['heldout_rmse_m'] / report['noise_floor_m'])
                    names, hit = _judge(report, name, true, parts)
                    claims.append('+'.join(names) or 'none')
                    hits += hit
                right, named, within, covered = (int(h) for h in hits)
                rows.append((kind, name, value, right, named, within, covered, seeds,
                             float(np.max(ratio)), float(np.max(seconds)), claims))
                if show:
                    show(rows[-1])
    return rows


def controller3d_clean(seeds, show=None):
    """Section 6b: clean 3-D recordings with and without tracker faults; a misplaced tendon."""
    rows = []
    outside = misplaced_tendon(ARM3D)
    for kind in PROFILES3D:
        for label, truth, faults in (
                ('clean', ARM3D, None), ('clean + tracker faults', ARM3D, CONTROLLER_FAULTS),
                (f'tendon_2 angle +{MISPLACED_ANGLE_RAD:g} rad (outside)', outside, None),
                (f'tendon_2 angle +{MISPLACED_ANGLE_RAD:g} rad + tracker faults', outside,
                 CONTROLLER_FAULTS)):
            claimed, explained, floors, outliers, best = [], 0, [], [], []
            for seed in range(seeds):
                report = controller3d_run(truth, kind, 950 + seed, faults)
                claimed.append('+'.join(entry_label(e) for e in report['selected_effects'])
                               or 'none')
                explained += report['explained']
                floors.append(report['noise_floor_m'])
                outliers.append(report['tracker_faults']['outliers'])
                best.append(best_candidate(report))
            rows.append((kind, label, seeds, claimed, explained, float(np.mean(floors)),
                         int(np.sum(outliers)), best))
            if show:
                show(rows[-1])
    return rows


def controller3d_coverage(seeds, show=None):
    """
    Section 6d: 95 % interval coverage at the moderate magnitude on the 3-D arm, per parameter.

    Only the true effect is fitted, as in section 5d.
    """
    rows = []
    for kind in PROFILES3D:
        for name, ladder in CONTROLLER3D_LADDER.items():
            effect = candidate3d(name)
            value = ladder[1]
            true = dict(zip([p for p, _ in parts3d(effect)], _values(value)))
            reports = [controller3d_run(effect.apply(ARM3D, value), kind, 1100 + seed,
                                        effects=[name], max_effects=1)
                       for seed in range(seeds)]
            for row in _coverage_rows(kind, name, true, reports):
                rows.append(row)
                if show:
                    show(row)
    return rows


def print_command_times(out):
    """Time the whole command on a 2-minute planar and 3-D bag, one after the other."""
    stage('the whole command on a 2-minute planar and 3-D bag')
    planar, spatial = controller_command_time(), controller_command_time(ARM3D_FILE)
    out['controller3d_command_s'] = {'planar': planar, '3-D': spatial}
    print_table_head('softarm discover on a 2-minute controller bag with faults (fresh '
                     'process, with plots; same run)',
                     '| arm | params | simulate options | discover [s] | target [s] |')
    options = ('--profile controller --duration 120 --effect tendon_friction=0.1 '
               '--outliers 0.01 --dropout 2 --duplicates 0.01')
    print(f'| planar | paper (default) | {options} | {planar:.1f} | 20 |')
    print(f'| 3-D, 3 tendons | config/i_support_3t.yaml | {options} | {spatial:.1f} | 20 |',
          flush=True)


def print_controller3d(out, seeds, command_time=True, clean=True):
    """Run and print section 6 (``command_time``, ``clean``: those parts too)."""
    if command_time:
        print_command_times(out)

    def clean_row(row):
        kind, label, n, claimed, explained, floor, outliers, best = row
        print(f'| {kind} | {label} | {n} | {", ".join(claimed)} | {explained}/{n} | '
              f'{floor * 1e3:.3f} | {outliers} | {"; ".join(best)} |', flush=True)

    def detection_row(row):
        kind, name, value, right, named, within, covered, n, ratio, secs, claims = row
        shown = ', '.join(f'{v:g}' for v in _values(value))
        print(f'| {kind} | {name} | {shown} | {right}/{n} | {named}/{n} | {within}/{n} | '
              f'{covered}/{n} | {ratio:.3f} | {secs:.1f} | {", ".join(claims)} |', flush=True)

    if clean:
        print_table_head('3-D controller-like recordings (3 tendons): no effect, tracker faults, '
                         'outside the catalog', '| profile | recording | n | effects claimed | '
                         'explained | mean floor [mm] | outliers rejected | best candidate |')
        out['controller3d_clean'] = controller3d_clean(seeds, clean_row)
    print_table_head('3-D controller-like recordings: detection (2 minutes, 3 tendons)',
                     '| profile | effect | magnitude | right effect set | right set or named '
                     'indistinguishable | each parameter within 30 % | truth in every 95 % '
                     'CI | worst held-out after / floor | worst analysis [s] | claimed |')
    out['controller3d_detection'] = controller3d_detection(seeds, detection_row)


def print_controller3d_coverage(out, seeds):
    """Run and print section 6d."""
    print_table_head('3-D controller-like recordings: 95 % interval coverage (moderate '
                     'magnitude, only the true effect fitted)',
                     '| profile | effect | true value | claimed | truth inside | '
                     'SD of estimates | mean CI half-width / 1.96 | mean bias |')
    out['controller3d_coverage'] = controller3d_coverage(seeds, _print_coverage_row)


def print_detection(out, seeds):
    """Run and print section 1."""
    rows, limits = detection(seeds)
    out['detection'], out['limits'] = rows, limits
    print('## Detection (standard SYNTHETIC recording, default noise)\n')
    print('| effect | magnitude | baseline excess over floor [mm] | found first | '
          'found alone | truth in 95 % CI | held-out after / floor |')
    print('|---|---|---|---|---|---|---|')
    for name, value, found, exact, covered, n, ratio, excess in rows:
        print(f'| {name} | {value:g} | {excess * 1e3:.2f} | {found}/{n} | {exact}/{n} | '
              f'{covered}/{found} | {ratio:.3f} |')
    print('\n| effect | detection limit (found in every seed from here up) |')
    print('|---|---|')
    for name, limit in limits.items():
        print(f'| {name} | {"above the ladder" if limit is None else f"{limit:g}"} '
              f'{EFFECTS[name].components[0].parameter} |')


def print_table_head(title, header):
    """Print a section ``title``, a markdown ``header`` row and its separator (as many cells)."""
    print(f'\n## {title}\n')
    print(header)
    print('|---' * (header.count('|') - 1) + '|', flush=True)


def print_table(out, key, rows, title, header, line):
    """Keep ``rows`` in ``out[key]`` and print them as a markdown table under ``title``."""
    out[key] = rows
    print_table_head(title, header)
    for row in rows:
        print(line(*row))


def print_clean(out, seeds):
    """Run and print section 2."""
    print_table(out, 'clean', clean(max(2, seeds // 2 + 1)), 'Clean recordings (no effect)',
                '| profile | noise | recordings | effects claimed | explained |',
                lambda kind, label, n, claimed, explained:
                f'| {kind} | {label} | {n} | {", ".join(claimed) or "none"} | {explained}/{n} |')


def print_coverage(out, seeds):
    """Run and print section 3."""
    print_table(out, 'coverage', coverage(seeds), '95 % interval coverage (standard recording)',
                '| effect | true value | truth inside | SD of estimates | mean CI half-width / '
                '1.96 | mean bias |',
                lambda name, value, inside, n, sd, half, bias:
                f'| {name} | {value:g} | {inside}/{n} | {sd:.3g} | {half:.3g} | {bias:+.2g} |')


def print_outside(out, seeds):
    """Run and print section 4."""
    print_table(out, 'outside', outside(max(2, seeds // 2 + 1)),
                'Effects outside the catalog (standard recording)',
                '| disturbance | recordings | explained | claimed | flagged |',
                lambda label, n, explained, claims, where:
                f'| {label} | {n} | {explained}/{n} | {", ".join(claims)} | '
                f'{", ".join(where)} |')


def main():
    """Run the sections and print markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seeds', type=int, default=5, help='seeds per detection cell')
    parser.add_argument('--quick', action='store_true', help='2 seeds everywhere (smoke run)')
    parser.add_argument('--json', metavar='FILE', help='also write the raw rows as JSON')
    parser.add_argument('--sections', default='detection,clean,coverage,outside',
                        help='comma-separated sections to run')
    parser.add_argument('--coverage-seeds', type=int,
                        help='seeds per cell of controller3d_coverage (default: --seeds)')
    parser.add_argument('--profiles', default=','.join(PROFILES3D),
                        help='controller3d sections: comma-separated profiles to run')
    parser.add_argument('--no-command-time', action='store_true',
                        help='controller3d: skip timing the whole command')
    parser.add_argument('--no-clean', action='store_true',
                        help='controller3d: skip the clean and outside recordings')
    parser.add_argument('--effects', help='controller3d sections: comma-separated labels of '
                        f'{list(CONTROLLER3D_LADDER)} to run (default all)')
    parser.add_argument('--quiet', action='store_true', help='no status line on stderr')
    args = parser.parse_args()
    with Progress('benchmark detection_limits', quiet=args.quiet):
        _sections(args)


def _sections(args):
    """Run the selected sections."""
    sections = set(args.sections.split(','))
    seeds = 2 if args.quick else args.seeds
    started = time.perf_counter()
    out = {}

    if 'detection' in sections:
        print_detection(out, seeds)
    if 'clean' in sections:
        print_clean(out, seeds)
    if 'coverage' in sections:
        print_coverage(out, 2 * seeds if args.quick else 20)
    if 'outside' in sections:
        print_outside(out, seeds)
    if 'controller' in sections:
        print_controller(out, seeds)
    if 'controller_coverage' in sections:
        print_controller_coverage(out, seeds)
    PROFILES3D[:] = args.profiles.split(',')
    if args.effects:
        chosen = args.effects.split(',')
        for name in list(CONTROLLER3D_LADDER):
            if name not in chosen:
                del CONTROLLER3D_LADDER[name]
    if 'controller3d' in sections:
        print_controller3d(out, seeds, not args.no_command_time, not args.no_clean)
    if 'controller3d_coverage' in sections:
        print_controller3d_coverage(out, args.coverage_seeds or seeds)
    print(f'\n({time.perf_counter() - started:.0f} s)')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(out, stream, indent=1, default=str)


if __name__ == '__main__':
    main()
