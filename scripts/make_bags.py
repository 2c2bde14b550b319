#!/usr/bin/env python3
"""
Regenerate the shipped bags in bags/ deterministically (same bytes on every run).

- bags/table1: the seed paper's Table I, eight MEASURED static points (the only real data);
- bags/sweep_clean, bags/sweep_friction: SYNTHETIC two-minute sweeps from the digital twin.

Usage: ``python scripts/make_bags.py [--only NAME ...] [--out DIR]``.
"""
import argparse
import os
import sys

import numpy as np

from softarm_model.analysis.recording import Recording
from softarm_model.bag import write_recording
from softarm_model.cli import main as softarm

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
START = 1767225600.0     # 2026-01-01T00:00:00Z; the paper gives no times, these are invented

# Table I of the seed paper, columns "Tension [N]", "x_exp [m]", "y_exp [m]", as printed.
TABLE_I = ((2.73, 0.1439, 0.0296),
           (3.47, 0.1409, 0.0343),
           (6.69, 0.1332, 0.0662),
           (6.94, 0.1324, 0.0629),
           (7.43, 0.1318, 0.0643),
           (7.93, 0.1252, 0.0671),
           (9.66, 0.1243, 0.0768),
           (10.90, 0.1210, 0.0800))
HOLD_MESSAGES = 11       # identical tension messages per point, 0.1 s apart (a 1 s hold)
POINT_SPACING_S = 2.0    # one point every 2 s; its tracker pose at the middle of the hold

SWEEPS = {
    'sweep_clean': ['--markers', '4', '--seed', '1'],
    'sweep_friction': ['--effect', 'tendon_friction=0.08', '--seed', '2'],
}
# Two minutes: 15 levels (0.5 to 10 N and back), 6 s holds, 2 s ramps; 100 Hz / 50 Hz.
SWEEP_ARGS = ['--profile', 'sweep', '--low', '0.5', '--high', '10', '--steps', '8',
              '--hold', '6', '--ramp', '2', '--tension-rate', '100', '--tracker-rate', '50',
              '--compression', 'zstd']


def table1_recording():
    """Return Table I as a Recording: each point a hold of tensions and one tracker pose."""
    table = np.asarray(TABLE_I)
    points = np.arange(len(table)) * POINT_SPACING_S
    offsets = np.arange(HOLD_MESSAGES) * 0.1
    tension_stamps = START + (points[:, None] + offsets[None, :]).ravel()
    tensions = np.zeros((tension_stamps.size, 2))
    tensions[:, 0] = np.repeat(table[:, 0], HOLD_MESSAGES)
    tip = np.zeros((len(table), 3))
    tip[:, :2] = table[:, 1:]
    return Recording(
        tension_stamps=tension_stamps, tensions=tensions,
        tracker_stamps=START + points + offsets[HOLD_MESSAGES // 2], tip=tip,
        tip_phi=np.full(len(table), np.nan), synthetic=False,
        description=('MEASURED: seed paper Table I, eight static points (tendon_1 tension, '
                     'magnetic-tracker tip x_exp, y_exp; tendon_2 slack). Stamps are '
                     'invented; orientation was not measured.'),
        metadata={'source': 'seed paper, Table I (x_exp, y_exp columns)',
                  'transcription': 'values as printed in Table I; T2 = 0 N, z = 0 m'})


def make(name, out_dir):
    """Write bag ``name`` into ``out_dir``; return its path."""
    path = os.path.join(out_dir, name)
    if name == 'table1':
        return write_recording(table1_recording(), path, compression='zstd')
    code = softarm(['simulate', '--out', path, *SWEEP_ARGS, *SWEEPS[name],
                    '--description', f'bags/{name}, made by scripts/make_bags.py'])
    if code:
        raise SystemExit(f'softarm simulate failed for {name}')
    return path


def main(argv=None):
    """Regenerate the requested bags (default: all)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    names = ['table1', *SWEEPS]
    parser.add_argument('--only', nargs='+', choices=names, default=names)
    parser.add_argument('--out', default=os.path.join(ROOT, 'bags'))
    args = parser.parse_args(argv)
    for name in args.only:
        print(make(name, args.out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
