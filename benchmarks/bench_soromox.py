"""
Benchmark calibrate + discover on the MEASURED SoRoMoX bag (8 static cases, 4 markers).

Prints wall and CPU time of each stage in process (after the numba cache is warm) beside
one batch solve of the 8 cases measured in the same run, and the held-out figures. Target:
the whole calibrate + discover run <= 60 s. Then what the model family can reach: each
case fitted alone with its own stiffness scales. Last, the tentacle's 22 recorded inputs
(geometry.md) solved cold one at a time with the discovered params, beside the batch. Run:

    .venv/bin/python benchmarks/bench_soromox.py
"""
import os
import time

import numpy as np

from softarm_model.analysis.cases import calibrate_cases, discover_cases, Fitter, \
    predict_cases, static_cases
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


def each_case_alone(params, cases):
    """Per case: its own two stiffness scales fitted on its markers; the tip error left."""
    out = []
    for case in cases:
        fitter = Fitter(params, [case], ('ae_scale', 'ei_scale'))
        values, _ = fitter.fit([0])
        tip = fitter.predict(values, [0])[0, -1]
        out.append((case.name, float(np.linalg.norm(tip - case.mean[-1]))))
    return out


def main():
    """Run the benchmark and print the table."""
    params = load_params(os.path.join(ROOT, 'config', 'soromox.yaml'))
    recording, _ = read_recording(os.path.join(ROOT, 'bags', 'soromox'),
                                  tendon_names=params.tendon_names)
    tensions = np.array([c.tensions for c in static_cases(recording, params)])
    predict_cases(params, tensions)                     # compile / load the cache
    _, solve_s, _ = _timed(predict_cases, params, tensions)
    (fitted, cal), cal_s, cal_cpu = _timed(calibrate_cases, recording, params)
    (updated, disc), disc_s, disc_cpu = _timed(discover_cases, recording, fitted)
    total = cal_s + disc_s
    print(f'batch solve of the 8 cases (baseline)   {solve_s * 1e3:8.1f} ms')
    print(f'calibrate ({cal["solves"]} batch solves)          {cal_s:8.1f} s wall '
          f'{cal_cpu:6.1f} s CPU')
    print(f'discover                                {disc_s:8.1f} s wall {disc_cpu:6.1f} s CPU')
    print(f'calibrate + discover: {total:.1f} s (target <= {TARGET_S:g} s): '
          f'{"PASS" if total <= TARGET_S else "MISS"}')
    print(f'held-out mean [mm], calibrated: {_mm(cal["heldout_error_m"])}')
    print(f'held-out mean [mm], discovered: {_mm(disc["after_heldout_error_m"])} '
          f'(added {", ".join(e["effect"] for e in disc["selected_effects"]) or "none"})')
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
