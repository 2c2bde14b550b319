#!/usr/bin/env python3
"""
The online estimator against issue 23's targets, on SYNTHETIC recordings (analysis/online.py).

The recordings are made by the code of ``softarm simulate --profile controller`` (the
controller profile 1-10 N, the simulator's default noise: 0.03 N load cells at 100 Hz,
0.5 mm per axis tracker at 50 Hz, 0.5 ms jitter; ``--drift`` semantics for the drifts),
2 minutes, planar (default params) and 3-tendon (config/i_support_3t.yaml). The noise-free
truth of every tracker sample is the same simulation with tracker noise 0 on the same seed
(the random draws are the same, so the stamps and tensions are identical).

Sections: (a) ei_scale drifting 1.0 -> 1.15 and 1.0 -> 0.85; (b) a clean recording;
(c) coverage of the served tip's 95 % ellipsoid; (d) a payload the tracked set (ei_scale
alone) cannot express; (e) estimator CPU per tracker sample. Prints markdown tables; the
exact command is the first line. Single process.

Usage: ``python benchmarks/bench_online.py [--seeds N] [--quick]``.
"""
import argparse
import os
import sys
import time

import numpy as np
from scipy.stats import chi2

from softarm_model.analysis.drift import Drift
from softarm_model.analysis.online import LEVELS, OnlineEstimator, PRIOR_FRACTION, \
    tip_covariance
from softarm_model.analysis.recording import predict, Recording
from softarm_model.analysis.residuals import describe_samples, high_frequency_noise
from softarm_model.analysis.simulate import controller_profile, Noise, simulate
from softarm_model.model import ArmParams, load_params
from softarm_model.model.scalars import select

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOISE = Noise()                     # simulate's defaults (the CLI's)
SIGMA_M = NOISE.tracker_m
TENSION_N = NOISE.tension_n
FLOOR = np.sqrt(3.0) * SIGMA_M      # RMS 3-D distance of isotropic per-axis noise sigma
SETTLE_S = 10.0
LOW_N, HIGH_N = 1.0, 10.0           # simulate --profile controller's --pretension, --high
COVERAGE = 0.95
COV_EVERY = 10                      # coverage on every 10th tracker sample (5 Hz)
CALIBRATION_S = 30.0                # the open loop's calibration recording
PAYLOAD_KG = 0.04
BUMP_M = 0.003                      # a tracker bumped: registration dx
WITHIN_S = 5.0
NAMES = ['ei_scale']


def arms():
    """Return [(label, params)]: planar default and the 3-tendon file."""
    return [('planar', ArmParams()),
            ('3-tendon', load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml')))]


def record(params, seed, duration, drift=(), truth=None):
    """Return (recording, noise-free tip (n, 3)) of ``simulate --profile controller``."""
    truth = params if truth is None else truth
    stamps, tensions = controller_profile(duration, LOW_N, HIGH_N, seed=seed,
                                          tendons=len(params.tendon_names))
    noisy = simulate(truth, stamps, tensions, noise=NOISE, seed=seed, drift=drift)
    exact = simulate(truth, stamps, tensions, noise=Noise(tracker_m=0.0), seed=seed,
                     drift=drift)
    assert np.array_equal(noisy.tracker_stamps, exact.tracker_stamps)
    return noisy, exact.tip


def splice(before, after, switch_s):
    """Return ``before``'s tracker samples until ``switch_s`` from the start, then ``after``'s."""
    late = before.tracker_stamps >= before.start + switch_s
    tip = np.where(late[:, None], after.tip, before.tip)
    return Recording(before.tension_stamps, before.tensions, before.tracker_stamps, tip,
                     np.where(late, after.tip_phi, before.tip_phi), None, None, True,
                     before.description, dict(before.metadata), None)


def drift_of(params, start, end):
    """Return the ``--drift ei_scale=START:END`` list."""
    return [Drift(select(params, NAMES)[0], start, end)]


def rms(values):
    """Return the root mean square of ``values``."""
    return float(np.sqrt(np.mean(np.square(values))))


def inside_ellipsoid(residual, cov, probability=COVERAGE):
    """Return (inside?, dof): the chi-square test of ``residual`` in ``cov`` on its rank."""
    w, V = np.linalg.eigh(cov)
    keep = w > 1e-12 * max(w[-1], 1e-300)
    z = (V.T @ residual)[keep]
    dof = int(np.count_nonzero(keep))
    return float(np.sum(z * z / w[keep])) <= chi2.ppf(probability, dof), dof


def replay_floor(recording, prediction):
    """Return the floor replay estimates (RMS 3-D noise from second differences) [m]."""
    rows = np.flatnonzero(prediction.valid)
    residual = recording.tip[rows] - prediction.sensor[rows]
    noise = high_frequency_noise(residual, describe_samples(
        recording.tracker_stamps[rows], prediction.tensions[rows],
        prediction.directions[rows], prediction.phi[rows], prediction.sensor[rows], []))
    return noise['floor_m'] if noise else float('nan')


def track(estimator, recording, prediction, exact=None, cov_every=0, tension_sigma=TENSION_N):
    """
    Run ``estimator`` over the valid samples; return a dict of arrays.

    With ``cov_every``: on every such sample the served tip's covariance (before the sample
    is seen, ``OnlineEstimator.tip_covariance``) and whether the noise-free tip lies in its
    95 % ellipsoid. CPU of the steps alone (process time).
    """
    rows = np.flatnonzero(prediction.valid)
    stamps = recording.tracker_stamps[rows]
    out = {'stamps': stamps, 'estimate': [], 'sigma': [], 'served': [], 'residual': [],
           'level': [], 'frozen': [], 'reason': [], 'inside': [], 'inside_t': [], 'dof': 0}
    cpu = 0.0
    for i, r in enumerate(rows):
        tensions, directions = prediction.tensions[r], prediction.directions[r]
        cov = None
        if cov_every and i % cov_every == 0:
            cov = estimator.tip_covariance(tensions, directions, stamps[i], tension_sigma)
        started = time.process_time()
        step = estimator.step(stamps[i], tensions, directions, recording.tip[r])
        cpu += time.process_time() - started
        if cov is not None and np.all(np.isfinite(step.predicted)):
            inside, out['dof'] = inside_ellipsoid(exact[r] - step.predicted, cov)
            out['inside'].append(inside)
            out['inside_t'].append(stamps[i])
        out['estimate'].append(step.estimate.copy())
        out['sigma'].append(step.sigma.copy())
        out['served'].append(step.predicted)
        out['residual'].append(step.residual)
        out['level'].append(LEVELS.index(step.health.level))
        out['frozen'].append(step.frozen)
        out['reason'].append(step.reason)
    for key in ('estimate', 'sigma', 'served', 'residual', 'level', 'frozen', 'inside',
                'inside_t'):
        out[key] = np.array(out[key])
    out['cpu_per_sample_s'] = cpu / max(rows.size, 1)
    out['rows'] = rows
    out['at_bound'] = bool(np.any(estimator.at_bound))
    out['gated'] = estimator.counts['gated']
    return out


def open_loop_coverage(params, recording, exact, names=(), parameter_cov=None,
                       tension_sigma=TENSION_N, cov_every=COV_EVERY):
    """Return (inside (n,), stamps, dof) of the open-loop tip of ``params`` on ``recording``."""
    prediction = predict(params, recording)
    rows = np.flatnonzero(prediction.valid)[::cov_every]
    inside, dof = [], 0
    for r in rows:
        cov = tip_covariance(params, prediction.tensions[r], prediction.directions[r],
                             tension_sigma, names, parameter_cov)
        ok, dof = inside_ellipsoid(exact[r] - prediction.sensor[r], cov)
        inside.append(ok)
    return np.array(inside), recording.tracker_stamps[rows], dof


def estimator(params, tension_sigma=TENSION_N, **options):
    """Return the estimator of ei_scale as the benchmark configures it."""
    return OnlineEstimator(params, NAMES, sigma_m=SIGMA_M, tension_sigma_n=tension_sigma,
                           **options)


def calibrate(params, seed, duration=CALIBRATION_S):
    """Return (ei_scale, its variance) fitted on a clean recording of another seed."""
    recording, _ = record(params, seed + 1000, duration)
    est = estimator(params, drift_rate={NAMES[0]: 0.0})     # recursive least squares
    run = track(est, recording, predict(params, recording))
    return float(run['estimate'][-1, 0]), float(run['sigma'][-1, 0] ** 2)


def scored(run, recording, prediction, exact, settle_s=SETTLE_S):
    """Return the errors after settling: online and open loop to the measurement and truth."""
    rows = run['rows']
    after = run['stamps'] >= recording.start + settle_s
    open_loop = recording.tip[rows] - prediction.sensor[rows]
    return {'online': rms(np.linalg.norm(run['residual'][after], axis=1)),
            'open_loop': rms(np.linalg.norm(open_loop[after], axis=1)),
            'online_truth': rms(np.linalg.norm((exact[rows] - run['served'])[after], axis=1)),
            'open_loop_truth': rms(np.linalg.norm((exact[rows] - prediction.sensor[rows])[after],
                                                  axis=1)),
            'after': after}


def fmt(value, scale=1.0, digits=3):
    """Format a number for a table ('-' for None/NaN)."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return '-'
    return f'{value * scale:.{digits}f}'


def mean_sd(values, scale=1.0, digits=3):
    """Return 'mean +- sd' of ``values`` (one value: itself)."""
    values = np.asarray(values, dtype=float) * scale
    if values.size == 1:
        return f'{values[0]:.{digits}f}'
    return f'{values.mean():.{digits}f} ± {values.std(ddof=1):.{digits}f}'


def table(header, rows):
    """Print a markdown table."""
    print('| ' + ' | '.join(header) + ' |')
    print('|' + '|'.join('---' for _ in header) + '|')
    for row in rows:
        print('| ' + ' | '.join(str(c) for c in row) + ' |')
    print()


def section_drift(label, params, seeds, duration, ends, cov_seeds):
    """Return (a): the rows of the drift table and the online coverage on the drift recordings."""
    rows, coverage = [], {}
    for end in ends:
        stats = []
        for seed in seeds:
            recording, exact = record(params, seed, duration, drift_of(params, 1.0, end))
            prediction = predict(params, recording)
            cov_every = COV_EVERY if seed in cov_seeds and end == ends[0] else 0
            run = track(estimator(params), recording, prediction, exact, cov_every)
            s = scored(run, recording, prediction, exact)
            s['replay_floor'] = replay_floor(recording, prediction)
            s['final'] = run['estimate'][-1, 0]
            s['final_sigma'] = run['sigma'][-1, 0]
            s['bad'] = run['at_bound'] or bool(run['frozen'][-1])
            s['gated'] = run['gated'] / run['rows'].size
            stats.append(s)
            if cov_every:
                late = run['inside_t'] >= recording.start + SETTLE_S
                coverage.setdefault(end, []).append(run['inside'][late])
        get = lambda key: [s[key] for s in stats]       # noqa: E731
        rows.append([label, f'1.0 -> {end:g}', len(seeds),
                     mean_sd(get('online'), 1e3), mean_sd(get('open_loop'), 1e3),
                     fmt(FLOOR, 1e3), mean_sd(get('replay_floor'), 1e3),
                     fmt(max(get('online')) / FLOOR, digits=2),
                     fmt(min(get('open_loop')) / FLOOR, digits=1),
                     mean_sd(get('online_truth'), 1e3), mean_sd(get('open_loop_truth'), 1e3),
                     mean_sd(get('final'), digits=4), fmt(np.mean(get('final_sigma')), digits=4),
                     f'{np.mean(get("gated")) * 100:.2f}', sum(get('bad'))])
    return rows, coverage


def section_clean(label, params, seeds, duration, case_seeds=()):
    """(b) and (c) on clean recordings: band, cost, open-loop and online coverage."""
    stats, cover = [], {'online': [], 'calibrated': [], 'prior': [], 'tension': [],
                        'online_no_tension': []}
    dof = {}
    prior_var = (PRIOR_FRACTION * np.ptp(select(params, NAMES)[0].bounds)) ** 2
    for seed in seeds:
        recording, exact = record(params, seed, duration)
        prediction = predict(params, recording)
        run = track(estimator(params), recording, prediction, exact, COV_EVERY)
        s = scored(run, recording, prediction, exact)
        after = s['after']
        band = np.abs(run['estimate'][:, 0] - 1.0) <= 1.96 * run['sigma'][:, 0]
        s['band'] = band[after].mean()
        s['band_end'] = bool(band[-1])
        s['ratio'] = s['online'] / s['open_loop']
        s['gated'] = run['gated'] / run['rows'].size
        stats.append(s)
        late = run['inside_t'] >= recording.start + SETTLE_S
        cover['online'].append(run['inside'][late])
        dof['online'] = run['dof']
        if seed not in case_seeds:
            bare = None
        else:   # the estimator without the load cells' noise in R and the served covariance
            bare = track(estimator(params, tension_sigma=0.0), recording, prediction, exact,
                         COV_EVERY, tension_sigma=0.0)
            late = bare['inside_t'] >= recording.start + SETTLE_S
            cover['online_no_tension'].append(bare['inside'][late])
        # Open loop: a calibration's value and interval; the prior as the interval; none.
        value, variance = calibrate(params, seed)
        calibrated = select(params, NAMES)[0].apply(params, value)
        for key, p, names, cov in (('calibrated', calibrated, NAMES, [[variance]]),
                                   ('prior', params, NAMES, [[prior_var]]),
                                   ('tension', params, (), None)):
            inside, stamps, dof[key] = open_loop_coverage(p, recording, exact, names, cov)
            cover[key].append(inside[stamps >= recording.start + SETTLE_S])
    return stats, cover, dof


def section_payload(label, params, seeds, duration, switch_s):
    """(d): a payload while only ei_scale is tracked, from the start or switched on."""
    rows = []
    loaded = params.replace(payload_mass=PAYLOAD_KG)
    bumped = select(params, ['tracker_registration.dx_m'])[0].apply(params, BUMP_M)
    lo, hi = select(params, NAMES)[0].bounds
    cases = [(f'{PAYLOAD_KG:g} kg payload', loaded, 0.0),
             (f'{PAYLOAD_KG:g} kg payload', loaded, switch_s),
             (f'tracker bumped {BUMP_M * 1e3:g} mm in x', bumped, switch_s)]
    for what, truth, when in cases:
        for seed in seeds:
            clean, _ = record(params, seed, duration)
            heavy, _ = record(params, seed, duration, truth=truth)
            recording = heavy if when == 0.0 else splice(clean, heavy, when)
            prediction = predict(params, recording)
            run = track(estimator(params), recording, prediction)
            t = run['stamps'] - recording.start - when
            on = t >= 0

            def first(mask):
                hit = np.flatnonzero(mask & on)
                return float(t[hit[0]]) if hit.size else None

            frozen = first(run['frozen'])
            estimate = run['estimate'][:, 0]
            value = estimate[np.flatnonzero(run['frozen'])[0]] if frozen is not None else \
                estimate[-1]
            margin = min(estimate[on].min() - lo, hi - estimate[on].max())
            after = prediction.sensor[run['rows']] - recording.tip[run['rows']]
            onset = 'from the start' if when == 0.0 else f'at {when:g} s'
            rows.append([label, f'{what} {onset}', seed,
                         fmt(first(run['level'] >= 1), digits=2),
                         fmt(first(run['level'] >= 2), digits=2),
                         fmt(frozen, digits=2),
                         fmt(float(value), digits=4), fmt(float(estimate[-1]), digits=4),
                         fmt(float(margin), digits=3), 'yes' if run['at_bound'] else 'no',
                         fmt(rms(np.linalg.norm(after[on], axis=1)), 1e3),
                         fmt(rms(np.linalg.norm(run['residual'][on], axis=1)), 1e3)])
    return rows


def section_cpu(label, params, duration):
    """(e): estimator CPU per tracker sample, with and without the tension noise in R."""
    recording, exact = record(params, 0, min(duration, 30.0))
    prediction = predict(params, recording)
    out = []
    for sigma in (TENSION_N, 0.0):
        run = track(estimator(params, tension_sigma=sigma), recording, prediction)
        out.append(run['cpu_per_sample_s'])
    est = estimator(params)
    rows = np.flatnonzero(prediction.valid)[:200]
    started = time.process_time()
    for r in rows:
        est.tip_covariance(prediction.tensions[r], prediction.directions[r])
    out.append((time.process_time() - started) / rows.size)
    started = time.process_time()
    for r in rows:
        predict(params, recording, stamps=recording.tracker_stamps[r:r + 1])
    out.append((time.process_time() - started) / rows.size)
    return [label] + [fmt(v, 1e3, 2) for v in out]


def main(argv=None):
    """Run the sections and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=20,
                        help='seeds of the clean and drift recordings and the coverage')
    parser.add_argument('--drift-seeds', type=int, default=5,
                        help='seeds of the 1.0 -> 1.15 drift and its coverage (default 5)')
    parser.add_argument('--case-seeds', type=int, default=3,
                        help='seeds of the second drift and the payload cases (default 3)')
    parser.add_argument('--quick', action='store_true',
                        help='40 s recordings, at most 3 seeds (a smoke run, not the targets)')
    args = parser.parse_args(argv)
    given = sys.argv[1:] if argv is None else list(argv)
    python = os.path.relpath(sys.executable, os.getcwd())
    print('`' + ' '.join([python, 'benchmarks/bench_online.py'] + given) + '`')
    duration = 40.0 if args.quick else 120.0
    seeds = list(range(min(args.seeds, 3) if args.quick else args.seeds))
    case_seeds = seeds[:min(args.case_seeds, len(seeds))]
    drift_seeds = seeds[:min(args.drift_seeds, len(seeds))]
    switch = duration / 2
    started = time.perf_counter()
    print()
    print(f'SYNTHETIC recordings: `simulate --profile controller` ({LOW_N:g}-{HIGH_N:g} N), '
          f'{duration:g} s, tracker {SIGMA_M * 1e3:g} mm per axis at '
          f'{NOISE.tracker_rate_hz:g} Hz, load cells {TENSION_N:g} N at '
          f'{NOISE.tension_rate_hz:g} Hz, seeds 0-{seeds[-1]}. Tracked: ei_scale (prior sigma '
          f'{PRIOR_FRACTION:g} x its bound range, drift rate the default), tracker sigma '
          f'{SIGMA_M * 1e3:g} mm, tension sigma {TENSION_N:g} N in R and in the served '
          f'covariance. Scored after {SETTLE_S:g} s.')
    print()
    drift_rows, clean, payload, cpu, drift_cov = [], {}, [], [], {}
    for label, params in arms():
        first, cov = section_drift(label, params, drift_seeds, duration, [1.15],
                                   set(drift_seeds))
        second, _ = section_drift(label, params, case_seeds, duration, [0.85], set())
        drift_rows += first + second
        drift_cov[label] = cov[1.15]
        clean[label] = section_clean(label, params, seeds, duration, case_seeds)
        payload += section_payload(label, params, case_seeds, duration, switch)
        cpu.append(section_cpu(label, params, duration))

    print('## (a) drift: ei_scale changes linearly over the recording, ei_scale tracked')
    print()
    print(f'Tip error [mm] RMS over the samples after {SETTLE_S:g} s (mean ± sd over seeds). '
          f'Floor: sqrt(3) x {SIGMA_M * 1e3:g} mm = {FLOOR * 1e3:.3f} mm for the isotropic '
          'simulated tracker; "replay floor": what replay estimates from the open-loop '
          "residual's second differences. The measured residual of a perfect model also "
          'carries the load cells\' noise (see (b), "perfect model"). Online: the prediction '
          'made before each sample was seen. "vs truth": the served tip against the '
          'noise-free one.')
    print()
    table(['arm', 'ei_scale', 'seeds', 'online', 'open loop', 'floor', 'replay floor',
           'online / floor (worst)', 'open loop / floor (best)', 'online vs truth',
           'open loop vs truth', 'final estimate', 'final sigma', 'gated %', 'frozen/bound'],
          drift_rows)

    print('## (b) clean recording (true ei_scale 1.0), ei_scale tracked')
    print()
    rows = []
    for label, (stats, _, _) in clean.items():
        get = lambda key: [s[key] for s in stats]       # noqa: E731
        rows.append([label, len(stats), f'{np.mean(get("band")) * 100:.1f}',
                     f'{min(get("band")) * 100:.1f}', f'{sum(get("band_end"))}/{len(stats)}',
                     mean_sd(get('online'), 1e3), mean_sd(get('open_loop'), 1e3),
                     f'{max(get("ratio")):.4f}', f'{np.mean(get("ratio")):.4f}',
                     mean_sd(get('online_truth'), 1e3), mean_sd(get('open_loop_truth'), 1e3),
                     f'{np.mean(get("gated")) * 100:.2f}'])
    print('"in band": |estimate - 1.0| <= 1.96 sigma (the estimate\'s own 95 % band), over the '
          'samples after settling (mean and worst seed) and at the end. Open loop here is the '
          "true params, so its measured error is the perfect model's: the floor with the "
          "load cells' noise carried to the tip.")
    print()
    table(['arm', 'seeds', 'in band % (mean)', 'in band % (worst)', 'in band at end',
           'online [mm]', 'open loop = perfect model [mm]', 'online / open loop (worst)',
           'online / open loop (mean)', 'online vs truth [mm]', 'open loop vs truth [mm]',
           'gated %'], rows)

    print("## (c) coverage: the noise-free tip inside the served tip's 95 % ellipsoid")
    print()
    print(f'Every {COV_EVERY}th tracker sample after {SETTLE_S:g} s, pooled over the seeds '
          "(per-seed min-max in brackets). Chi-square on the covariance's rank (3 dof "
          'for the 3-tendon arm; 2 for the planar one, whose z is exact and carries no '
          "variance). The served covariance is `tip_covariance`: the load cells' noise to "
          'second order plus the parameter covariance through the parameter Jacobian; the '
          "tracker's noise is not in it (it is the prediction's covariance).")
    print()
    rows = []
    labels = {'calibrated': "open loop: calibrated ei_scale, the calibration's variance "
                            f'({CALIBRATION_S:g} s recording, other seed)',
              'prior': f'open loop: true params, the prior ({PRIOR_FRACTION:g} x range) as '
                       'the interval',
              'tension': "open loop: true params, load cells' noise alone",
              'online': 'online (clean): estimator covariance',
              'online_no_tension': 'online (clean), no tension noise in R nor the covariance',
              'drift': 'online (ei_scale 1.0 -> 1.15): estimator covariance'}
    for label, (_, cover, dof) in clean.items():
        groups = dict(cover, drift=drift_cov[label])
        for key in ('calibrated', 'prior', 'tension', 'online', 'online_no_tension', 'drift'):
            parts = groups[key]
            pooled = np.concatenate(parts)
            per = [p.mean() for p in parts]
            half = 1.96 * np.sqrt(COVERAGE * (1 - COVERAGE) / pooled.size)
            rows.append([label, labels[key], len(parts), pooled.size,
                         f'{pooled.mean() * 100:.1f}',
                         f'[{min(per) * 100:.1f}, {max(per) * 100:.1f}]',
                         f'±{half * 100:.1f}', dof.get(key, dof['online'])])
    table(['arm', 'served tip', 'seeds', 'samples', 'inside %', 'per seed %',
           '95 % binomial half width (independent samples)', 'dof'], rows)

    print('## (d) effects outside the tracked set (only ei_scale tracked)')
    print()
    print(f"Times [s] from the effect's onset to the first WARN / ERROR / freeze (target: "
          f'WARN or ERROR within {WITHIN_S:g} s); ei_scale when frozen (or at the end), its '
          'closest approach to a bound [0.5, 2.0] after the onset; RMS residual [mm] after '
          'the onset, open loop and online.')
    print()
    table(['arm', 'effect', 'seed', 'WARN after', 'ERROR after', 'frozen after',
           'ei_scale frozen at', 'ei_scale at end', 'margin to bound', 'at bound',
           'open loop [mm]', 'online [mm]'], payload)

    print('## (e) estimator CPU per tracker sample [ms] (process time, shared 2-core machine)')
    print()
    table(['arm', 'step, tension noise in R', 'step, without', 'served tip covariance',
           'one open-loop prediction (predict, for scale)'], cpu)
    print(f'Total wall time {time.perf_counter() - started:.0f} s.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
