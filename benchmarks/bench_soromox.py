"""
Benchmark calibrate + discover on the MEASURED SoRoMoX bag (14 static cases, 2 sessions).

Prints wall and CPU time of each stage in process (after the numba cache is warm) beside
one batch solve of the 14 cases measured in the same run, the load average, and the
held-out figures. Target: the whole calibrate + discover run <= 60 s. Then the table of
issue 25, per-marker mean Euclidean error [mm]: leave-one-case-out on all 14 cases (the
marker mounts fitted per session), and cross-session: calibrate + discover on session A,
judged on session B (target: tip <= 12 mm), and B -> A (B's levels stop at 5.5 N: the
7.7 N cases of A are an extrapolation), each with the params discover returns (the mounts
fitted on the other session carried over, as the shipped route does); beside them, the
judged session with the file's mounts. Then what
the model family can reach: each case fitted alone with its own stiffness scales. Last, the
tentacle's 22 recorded inputs (geometry.md) solved cold one at a time with the discovered
params, beside the batch. Run:

    .venv/bin/python benchmarks/bench_soromox.py [--skip-cross] [--skip-extra]
"""
import argparse
import os
import time

import numpy as np

from softarm_model.analysis.cases import calibrate_cases, discover_cases, Fitter, \
    predict_cases, static_cases
from softarm_model.analysis.cases.sessions import cross_session
from softarm_model.bag import read_recording
from softarm_model.model import load_params, solve, Status

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET_S = 60.0
SPOOL_M = 0.0325                # the data's tensions are (file value) / 0.0325
LEVELS = (0.05, 0.1, 0.12, 0.15, 0.18, 0.2, 0.25)
PAIRS = ((0.1, 0.1), (0.2, 0.2), (0.1, 0.2), (0.15, 0.2), (0.2, 0.1), (0.2, 0.15),
         (0.1, 0.05), (0.05, 0.1))


def _timed(fn, *args, **kwargs):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - wall, time.process_time() - cpu


def _mm(stats):
    return ', '.join(f'{m["name"]} {m["mean"] * 1e3:.1f}' for m in stats)


def _row(label, judged, stats):
    by = {m['name']: m['mean'] * 1e3 for m in stats}
    return f'| {label} | {judged} | {by["M4"]:.1f} | {by["M1"]:.1f} | {by["M2"]:.1f} | ' \
        f'{by["M3"]:.1f} |'


def _effects(report):
    return ', '.join(f'{e["effect"]} {e["estimate"]:+.4g}' if 'estimate' in e else e['effect']
                     for e in report['selected_effects']) or 'none'


def each_case_alone(params, cases):
    """Per case: its own two stiffness scales fitted on its markers; the tip error left."""
    out = []
    for case in cases:
        fitter = Fitter(params, [case], ('ae_scale', 'ei_scale'))
        values, _ = fitter.fit([0])
        tip = fitter.predict(values, [0])[0, -1]
        out.append((case.name, float(np.linalg.norm(tip - case.mean[-1]))))
    return out


def main(argv=None):
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--skip-cross', action='store_true', help='no cross-session rows')
    parser.add_argument('--skip-extra', action='store_true',
                        help='no per-case fits and no cold solves')
    args = parser.parse_args(argv)
    params = load_params(os.path.join(ROOT, 'config', 'soromox.yaml'))
    recording, _ = read_recording(os.path.join(ROOT, 'bags', 'soromox'),
                                  tendon_names=params.tendon_names)
    tensions = np.array([c.tensions for c in static_cases(recording, params)])
    predict_cases(params, tensions)                     # compile / load the cache
    _, solve_s, _ = _timed(predict_cases, params, tensions)
    (fitted, cal), cal_s, cal_cpu = _timed(calibrate_cases, recording, params)
    (updated, disc), disc_s, disc_cpu = _timed(discover_cases, recording, fitted)
    total = cal_s + disc_s
    print(f'load average at the end: {", ".join(f"{x:.1f}" for x in os.getloadavg())} '
          f'({os.cpu_count()} cores)')
    print(f'batch solve of the {len(tensions)} cases (baseline)  {solve_s * 1e3:8.1f} ms')
    print(f'calibrate ({cal["solves"]} batch solves)          {cal_s:8.1f} s wall '
          f'{cal_cpu:6.1f} s CPU')
    print(f'discover                                {disc_s:8.1f} s wall {disc_cpu:6.1f} s CPU')
    print(f'calibrate + discover: {total:.1f} s (target <= {TARGET_S:g} s): '
          f'{"PASS" if total <= TARGET_S else "MISS"}')
    print(f'held-out mean [mm], calibrated: {_mm(cal["heldout_error_m"])}')
    print(f'held-out mean [mm], discovered: {_mm(disc["after_heldout_error_m"])} '
          f'(added {_effects(disc)})')
    rows = [_row(f'the {len(tensions)} cases, leave-one-case-out', f'the {len(tensions)}',
                 disc['after_heldout_error_m'])]
    if not args.skip_cross:
        for train, test in (('session_a', 'session_b'), ('session_b', 'session_a')):
            report, wall, _ = _timed(cross_session, recording, params, train, test)
            print(f'{train} -> {test} ({wall:.1f} s): added {_effects(report)}; '
                  f'{train} held out {_mm(report["train_heldout_error_m"])}; on {test} '
                  f'with the file\'s mounts: {_mm(report["file_mounts_error_m"])}; tip per '
                  f'case: ' + ', '.join(f'{c} {e["M4"] * 1e3:.1f}' for c, e in
                                        report['heldout_per_case_m'].items()))
            rows.append(_row(f'{train} ({len(report["train_cases"])} cases)',
                             f'{test} ({len(report["test_cases"])} cases)',
                             report['heldout_error_m']))
    print('| fitted on | judged on | tip (M4) | M1 | M2 | M3 |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(rows))
    if args.skip_extra:
        return
    alone = each_case_alone(fitted, static_cases(recording, fitted))
    print('tip error [mm] with each case fitted alone (its own AE and EI scales, every '
          'marker): ' + ', '.join(f'{name} {err * 1e3:.1f}' for name, err in alone))
    cold_solves(updated)


def cold_solves(params):
    """Solve the 22 recorded inputs cold, one at a time; compare with one batch solve."""
    inputs = [(u, 0.0) for u in LEVELS] + [(0.0, u) for u in LEVELS] + list(PAIRS)
    tensions = np.array(inputs) / SPOOL_M
    batch = solve(params, tensions)
    results, wall = [], time.perf_counter()
    for row in tensions:
        results.append(solve(params, row))
    wall = (time.perf_counter() - wall) / len(tensions)
    ok = [r.ok for r in results]
    gap = max(float(np.max(np.abs(r.sensor - s))) for r, s in zip(results, batch.sensor)
              if r.ok) if any(ok) else float('nan')
    iterations = [int(r.iterations) for r in results]
    print(f'the 22 recorded inputs: cold single solves OK {sum(ok)}/{len(ok)}, '
          f'{wall * 1e3:.2f} ms each, iterations median {int(np.median(iterations))} '
          f'(max {max(iterations)}); batch OK {int(np.sum(batch.status == Status.OK))}/'
          f'{len(ok)}; largest cold-batch tip gap {gap * 1e6:.3f} um')


if __name__ == '__main__':
    main()
