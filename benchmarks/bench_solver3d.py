"""
Benchmark the 3-D solver (three tendons) against a scipy reference of the same equations.

Prints, for config/i_support_3t.yaml with friction: single cold and warm solve medians,
batch throughput (random tensions and a smooth time series), and each method's tip error
against a converged RK4 solve (2561 nodes). The scipy reference is
``model.reference3d`` (DOP853 + MINPACK hybr) with tolerances loose enough to meet the same
accuracy. Run:

    .venv/bin/python benchmarks/bench_solver3d.py
"""
import argparse
import os
import statistics
import time

import numba
import numpy as np

from softarm_model.model import load_params, solve
from softarm_model.model.reference3d import solve_reference
from timing import cpu_seconds, load_line, median_seconds

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--batch', type=int, default=20000, help='batch size')
    parser.add_argument('--repeats', type=int, default=300, help='single-solve repeats')
    parser.add_argument('--probes', type=int, default=10, help='scipy reference solves')
    args = parser.parse_args()

    params = load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml')).replace(mu=0.1)
    rng = np.random.default_rng(0)
    tensions = rng.uniform(0.0, 10.0, (args.batch, 3))
    directions = rng.choice([-1.0, 1.0], size=(args.batch, 3))
    # A controller-like series: tensions wander smoothly (100 Hz, about 1 N/s per tendon).
    walk = np.clip(5.0 + np.cumsum(rng.normal(0.0, 0.01, (args.batch, 3)), axis=0), 0.0, 10.0)
    probe, probe_dirs = tensions[:args.probes], directions[:args.probes]
    fine = solve(params.replace(nodes=2561, tolerance=1e-13), probe, directions=probe_dirs)
    reference_tips = np.stack([fine.x[:, -1], fine.y[:, -1], fine.z[:, -1]], axis=-1)
    solve(params, probe[:2], directions=probe_dirs[:2])      # compile (cached on disk)
    solve(params, probe[0], directions=probe_dirs[0])

    def tip_error(tips):
        return float(np.max(np.linalg.norm(np.asarray(tips) - reference_tips, axis=1)))

    scipy_times, scipy_tips = [], []
    for i in range(args.probes):
        start = time.perf_counter()
        _, points, _, _ = solve_reference(params, probe[i], probe_dirs[i], rtol=1e-8,
                                          atol=1e-11, X=np.array([params.length]))
        scipy_times.append(time.perf_counter() - start)
        scipy_tips.append(points[-1])
    scipy_single = statistics.median(scipy_times)

    def tips(result):
        return np.stack([result.x[..., -1], result.y[..., -1], result.z[..., -1]], axis=-1)

    cold_tips = [tips(solve(params, probe[i], directions=probe_dirs[i]))
                 for i in range(args.probes)]
    cold = median_seconds(lambda: solve(params, probe[3], directions=probe_dirs[3]),
                          args.repeats)
    previous = solve(params, probe[3], directions=probe_dirs[3])
    nudged = probe[3] + [0.01, -0.01, 0.005]
    warm = median_seconds(lambda: solve(params, nudged, directions=probe_dirs[3],
                                        initial=previous), args.repeats)
    cold_cpu = cpu_seconds(lambda: solve(params, probe[3], directions=probe_dirs[3]),
                           args.repeats)
    warm_cpu = cpu_seconds(lambda: solve(params, nudged, directions=probe_dirs[3],
                                         initial=previous), args.repeats)
    warm_result = solve(params, nudged, directions=probe_dirs[3], initial=previous)
    warm_ref = solve(params.replace(nodes=2561, tolerance=1e-13), nudged,
                     directions=probe_dirs[3])
    warm_error = float(np.linalg.norm(tips(warm_result) - tips(warm_ref)))
    batch_random = median_seconds(lambda: solve(params, tensions, directions=directions), 3)
    batch_walk = median_seconds(lambda: solve(params, walk), 3)
    batch_cpu = cpu_seconds(lambda: solve(params, tensions, directions=directions), 3)
    walk_cpu = cpu_seconds(lambda: solve(params, walk), 3)
    batch = solve(params, tensions, directions=directions)
    batch_error = tip_error(tips(batch)[:args.probes])

    threads = numba.get_num_threads()
    print(f'3-D solver, three tendons (config/i_support_3t.yaml, mu = 0.1), '
          f'{params.nodes} nodes, {threads} numba threads, {os.cpu_count()} CPUs')
    print()
    print('| case | this solver | scipy reference (DOP853 + hybr) | tip error (solver / '
          'scipy) |')
    print('|---|---|---|---|')
    print(f'| single cold solve | {cold * 1e3:.3f} ms | {scipy_single * 1e3:.1f} ms | '
          f'{tip_error(cold_tips) * 1e6:.2f} um / {tip_error(scipy_tips) * 1e6:.2f} um |')
    print(f'| single warm solve | {warm * 1e3:.3f} ms | {scipy_single * 1e3:.1f} ms (no warm '
          f'start) | {warm_error * 1e6:.2f} um |')
    print(f'| batch, random tensions | {args.batch / batch_random:,.0f} solves/s | '
          f'{1.0 / scipy_single:,.0f} solves/s | {batch_error * 1e6:.2f} um |')
    print(f'| batch, smooth series | {args.batch / batch_walk:,.0f} solves/s | '
          f'{1.0 / scipy_single:,.0f} solves/s | |')
    print()
    print(f'CPU time per batch solve (all threads; the wall-clock figure on idle cores is '
          f'about {threads} / this): random {batch_cpu / args.batch * 1e6:.1f} us, smooth '
          f'{walk_cpu / args.batch * 1e6:.1f} us, i.e. '
          f'{threads * args.batch / batch_cpu:,.0f} and {threads * args.batch / walk_cpu:,.0f} '
          f'solves/s on {threads} idle cores; single solves, CPU per call: cold '
          f'{cold_cpu * 1e3:.3f} ms, warm {warm_cpu * 1e3:.3f} ms; {load_line()}')
    print(f'converged: batch {int(batch.ok.sum())}/{args.batch}; median iterations cold '
          f'{int(np.median(batch.iterations))}, warm {int(warm_result.iterations)}; '
          f'speed-up over scipy, cold: {scipy_single / cold:,.0f}x')


if __name__ == '__main__':
    main()
