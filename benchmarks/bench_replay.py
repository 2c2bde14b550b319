#!/usr/bin/env python3
"""
Replay speed on a two-minute bag (about 6,000 tracker poses): read, solve, write, total.

Target (issue 4): <= 2 s of solving. Usage: ``python benchmarks/bench_replay.py [BAG]``
(default: bags/sweep_clean, 118 s, 5,899 poses at 50 Hz with 4 markers). Prints figures;
exits 1 if the solving target is missed.
"""
import os
import sys
import tempfile
import time

import numpy as np

from softarm_model.analysis.recording import predict
from softarm_model.bag import read_recording, write_recording
from softarm_model.commands import replay
from softarm_model.model import ArmParams, solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET_SOLVE_S = 2.0


def _best(fn, repeat=3):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main(argv=None):
    """Run the benchmark and print a table of timings."""
    argv = sys.argv[1:] if argv is None else argv
    bag = argv[0] if argv else os.path.join(ROOT, 'bags', 'sweep_clean')
    params = ArmParams()
    solve(params, np.array([[1.0, 0.0], [2.0, 0.0]]))   # compile once, outside the timings
    read_s, (recording, account) = _best(lambda: read_recording(bag))
    n = recording.tracker_stamps.size
    # The first call, as the CLI makes it.
    analyse_s, (report, arrays) = _best(lambda: replay.analyse(params, recording, account),
                                        repeat=1)
    predict_s, prediction = _best(lambda: predict(params, recording))
    solve_s, _ = _best(lambda: solve(params, prediction.tensions[prediction.covered],
                                     directions=prediction.directions[prediction.covered]))
    with tempfile.TemporaryDirectory() as tmp:
        write_s, _ = _best(lambda: write_recording(
            recording, os.path.join(tmp, 'predictions'), compression='zstd',
            predictions=replay._prediction_arrays(recording, arrays['prediction'],
                                                  arrays['errors'])), repeat=1)
    rows = [('read bag (decode by offsets)', read_s, account['read'], 'messages'),
            ('solve (batch shooting)', solve_s, n, 'poses'),
            ('predict (directions + solve)', predict_s, n, 'poses'),
            ('replay analysis, first call', analyse_s, n, 'poses'),
            ('write predictions bag (zstd)', write_s, n, 'poses')]
    duration = recording.tracker_stamps[-1] - recording.tracker_stamps[0]
    print(f'bag: {bag} ({duration:.0f} s, {n} tracker poses, {account["read"]} messages)')
    for name, seconds, count, unit in rows:
        print(f'{name:<38} {seconds:8.3f} s  {count / seconds:12,.0f} {unit}/s')
    ok = analyse_s <= TARGET_SOLVE_S
    print(f'solving for replay: {analyse_s:.3f} s (target <= {TARGET_SOLVE_S:g} s): '
          f'{"PASS" if ok else "FAIL"}; tip RMS {report["tip_error_mm"]["rms"]:.3f} mm')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
