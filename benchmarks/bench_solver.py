"""
Benchmark the solver against a plain scipy solve_ivp functional iteration, in one run.

Prints single cold-solve and warm-solve medians, batch throughput, and each method's tip
error against a converged reference (RK4 with 2561 nodes). Run:

    .venv/bin/python benchmarks/bench_solver.py
"""
import argparse
import os
import statistics
import time

import numpy as np

from softarm_model.model import ArmParams, solve
from softarm_model.model._kernel import N_CURVE
from softarm_model.model.solver import functional_iteration
from timing import load_line, median_seconds


def main():
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--batch', type=int, default=6000, help='batch size')
    parser.add_argument('--repeats', type=int, default=200, help='single-solve repeats')
    args = parser.parse_args()

    params = ArmParams(mu=0.1)
    rng = np.random.default_rng(0)
    tensions = np.column_stack([rng.uniform(0.5, 11.0, args.batch),
                                rng.uniform(0.0, 2.0, args.batch)])
    directions = rng.choice([-1.0, 1.0], size=(args.batch, 2))
    probe = tensions[:20]
    probe_dirs = directions[:20]
    reference = solve(params.replace(nodes=2561, tolerance=1e-13), probe,
                      directions=probe_dirs).tip[:, :2]
    solve(params, probe[:2], directions=probe_dirs[:2])   # compile (cached on disk)
    solve(params, probe[0], directions=probe_dirs[0])

    def tip_error(tips):
        return float(np.max(np.linalg.norm(np.asarray(tips)[:, :2] - reference, axis=1)))

    # Baseline: the paper's functional iteration (Fig. 5) with scipy's RK45, tolerances set
    # just tight enough to meet the same 1e-6 m accuracy.
    def baseline(i):
        curve = np.empty((params.nodes, N_CURVE))
        functional_iteration(params, probe[i], probe_dirs[i], curve, rtol=1e-9, atol=1e-12)
        return curve[-1]

    base_times, base_tips = [], []
    for i in range(len(probe)):
        start = time.perf_counter()
        end = baseline(i)
        base_times.append(time.perf_counter() - start)
        base_tips.append(end[:2])
    base_single = statistics.median(base_times)

    cold_tips = [solve(params, probe[i], directions=probe_dirs[i]).tip for i in range(20)]
    cold = median_seconds(lambda: solve(params, probe[3], directions=probe_dirs[3]),
                          args.repeats)
    # Warm: the controller's case, a small change from the previous tensions.
    previous = solve(params, probe[3], directions=probe_dirs[3])
    nudged = probe[3] + [0.01, 0.0]
    warm = median_seconds(lambda: solve(params, nudged, directions=probe_dirs[3],
                                        initial=previous), args.repeats)
    warm_tip = solve(params, nudged, directions=probe_dirs[3], initial=previous).tip
    warm_ref = solve(params.replace(nodes=2561, tolerance=1e-13), nudged,
                     directions=probe_dirs[3]).tip
    batch_time = median_seconds(lambda: solve(params, tensions, directions=directions), 5)
    batch_tips = solve(params, tensions[:20], directions=directions[:20]).tip

    rows = [
        ('scipy solve_ivp functional iteration (baseline)', base_single, 1 / base_single,
         tip_error(base_tips)),
        ('solve(), single cold', cold, 1 / cold, tip_error(cold_tips)),
        ('solve(), single warm-started', warm, 1 / warm,
         float(np.linalg.norm(warm_tip[:2] - warm_ref[:2]))),
        (f'solve(), batch of {args.batch}', batch_time / args.batch,
         args.batch / batch_time, tip_error(batch_tips)),
    ]
    print(f'cores: {os.cpu_count()}, nodes: {params.nodes}, mu = {params.mu}, '
          f'tensions 0.5-11 N / 0-2 N, mixed directions; {load_line()}')
    print(f'{"method":50s} {"time/solve":>12s} {"solves/s":>11s} {"speed-up":>9s} '
          f'{"tip err [m]":>12s}')
    for name, seconds, rate, err in rows:
        print(f'{name:50s} {seconds * 1e3:9.4f} ms {rate:11.0f} {base_single / seconds:8.0f}x '
              f'{err:12.2e}')


if __name__ == '__main__':
    main()
