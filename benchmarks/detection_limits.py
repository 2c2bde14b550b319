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

Prints markdown tables (docs/discover.md quotes them). Single process. Run:

    .venv/bin/python benchmarks/detection_limits.py [--seeds 5] [--json FILE] [--quick]
        [--sections detection,clean,coverage,outside,controller,controller_coverage]
"""
import argparse
import json
import time

import numpy as np

from softarm_model.analysis.discover import discover
from softarm_model.analysis.simulate import (add_faults, antagonistic_profile, controller_profile,
                                             creep, Faults, hold_profile, Noise, out_of_plane,
                                             simulate, sweep_levels, tracker_rotation)
from softarm_model.commands.common import Progress, stage
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams, EFFECTS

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
                    lo, hi = report['selected_effects'][0]['ci95'][EFFECTS[name].parameter]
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
            parameter = EFFECTS[name].parameter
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
            found, got = 0, {p: [] for p in true}
            for seed in range(seeds):
                rec = simulate(effect.apply(PAPER, value),
                               *controller_profiles(kind, 1100 + seed),
                               noise=CONTROLLER_NOISE, seed=1100 + seed)
                report = report_dict(discover(rec, PAPER, effects=[name], max_effects=1))
                chosen = report['selected_effects'] or report['candidates']
                found += bool(report['selected_effects'])
                for p in true:
                    got[p].append((chosen[0]['parameters'][p], *chosen[0]['ci95'][p]))
            for p, t in true.items():
                est = np.array(got[p])
                inside = int(np.sum((est[:, 1] <= t) & (t <= est[:, 2])))
                rows.append((kind, name, p, t, found, inside, seeds,
                             float(np.std(est[:, 0], ddof=1)) if seeds > 1 else float('nan'),
                             float(np.mean(est[:, 2] - est[:, 1])) / 2 / 1.96,
                             float(np.mean(est[:, 0])) - t))
                if show:
                    show(rows[-1])
    return rows


def controller_detection(seeds, show=None):
    """Section 5a: each effect at two magnitudes on both profiles (``show`` each row)."""
    rows = []
    for kind in ('antagonistic', 'controller'):
        for name, ladder in CONTROLLER_LADDER.items():
            effect = EFFECTS[name]
            parameters = [p.parameter for p in effect.components]
            for value in ladder:
                truth = effect.apply(PAPER, value)
                right = within = covered = named = 0
                ratio, seconds = [], []
                for seed in range(seeds):
                    report = controller_run(truth, kind, 900 + seed)
                    seconds.append(report['seconds'])
                    names = [e['name'] for e in report['selected_effects']]
                    ratio.append(report['after']['heldout_rmse_m'] / report['noise_floor_m'])
                    alike = report['verdict'].get('indistinguishable') or {}
                    named += names == [name] or \
                        [name] in [a['effects'] for a in alike.get('alternatives', [])]
                    if names != [name]:
                        continue
                    right += 1
                    sel = report['selected_effects'][0]
                    true = dict(zip(parameters, _values(value)))
                    null = dict(zip(parameters, _values(effect.null)))
                    within += all(abs(sel['parameters'][p] - true[p]) <=
                                  0.3 * abs(true[p] - null[p]) for p in parameters)
                    covered += all(sel['ci95'][p][0] <= true[p] <= sel['ci95'][p][1]
                                   for p in parameters)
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


def controller_command_time():
    """Section 5c: the whole command (fresh process, with plots) on one faulty bag."""
    import os
    import subprocess
    import sys
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, 'bag')
        run_cli = [sys.executable, '-m', 'softarm_model.cli']
        subprocess.run(run_cli + ['simulate', '--profile', 'controller', '--duration', '120',
                                  '--effect', 'tendon_friction=0.1', '--outliers', '0.01',
                                  '--dropout', '2', '--duplicates', '0.01', '--out', bag],
                       check=True, capture_output=True)
        started = time.perf_counter()
        subprocess.run(run_cli + ['discover', bag, '--out', os.path.join(tmp, 'd')],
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


def print_controller_coverage(out, seeds):
    """Run and print section 5d."""
    def row(cells):
        kind, name, parameter, true, found, inside, n, sd, half, bias = cells
        print(f'| {kind} | {name} | {parameter} = {true:g} | {found}/{n} | {inside}/{n} | '
              f'{sd:.3g} | {half:.3g} | {bias:+.2g} |', flush=True)

    print_table_head('Controller-like recordings: 95 % interval coverage (moderate '
                     'magnitude)', '| profile | effect | true value | claimed | truth inside | '
                     'SD of estimates | mean CI half-width / 1.96 | mean bias |')
    out['controller_coverage'] = controller_coverage(seeds, row)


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
              f'{EFFECTS[name].parameter} |')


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
    print(f'\n({time.perf_counter() - started:.0f} s)')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(out, stream, indent=1, default=str)


if __name__ == '__main__':
    main()
