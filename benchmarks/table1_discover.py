"""
Discover on the seed paper's eight MEASURED Table I points, and what they cannot tell.

Runs discover (leave-one-point-out) on bags/table1 as recorded (every point approached by
loading, as its invented stamps say), with no noise floor and with an assumed 1 mm tracker
sigma per axis; then on the same measured tips with a tension history in which every point
is approached by unloading (an overshoot of 1 N first), because static points do not record
the direction of the last tendon motion that friction depends on. Prints one table row per
run. Run:

    .venv/bin/python benchmarks/table1_discover.py
"""
import os

import numpy as np

from softarm_model.analysis.discover import discover
from softarm_model.analysis.recording import Recording
from softarm_model.bag import read_recording
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def approached_by_unloading(recording, overshoot_n=1.0, hold_s=2.0):
    """Rebuild the tension history so each measured tip is reached by releasing tension."""
    holds = []
    for stamp in recording.tracker_stamps:
        before = recording.tension_stamps <= stamp
        holds.append(recording.tensions[np.flatnonzero(before)[-1]])
    stamps, tensions, tracker = [], [], []
    t = 0.0
    for level in holds:
        for value, duration in ((level + [overshoot_n, 0.0], hold_s), (level, hold_s)):
            grid = t + np.arange(0.0, duration, 0.05)
            stamps.append(grid)
            tensions.append(np.repeat(np.asarray(value)[None, :], grid.size, axis=0))
            t += duration
        tracker.append(t - hold_s / 2)
    return Recording(np.concatenate(stamps), np.concatenate(tensions), np.array(tracker),
                     recording.tip, recording.tip_phi, synthetic=False,
                     description=recording.description + ' (tension history re-made: every '
                     'point approached by unloading)', metadata=dict(recording.metadata))


def row(label, report):
    """Format one result line."""
    best = min((c for c in report['candidates'] if c['identifiable']),
               key=lambda c: c['heldout_rmse_m'])
    (name, value), = [(k, v) for k, v in best['parameters'].items()]
    lo, hi = best['ci95'][name]
    chosen = ', '.join(e['name'] for e in report['selected_effects']) or 'none'
    unidentifiable = ', '.join(c['name'] for c in report['candidates']
                               if not c['identifiable']) or 'none'
    floor = report['noise_floor_m']
    return (f'| {label} | {report["baseline"]["heldout_rmse_m"] * 1e3:.2f} | '
            f'{"-" if floor is None else f"{floor * 1e3:.2f}"} | {best["name"]} {name} = '
            f'{value:.4g} [{lo:.4g}, {hi:.4g}] | {best["heldout_rmse_m"] * 1e3:.2f} | '
            f'{best["folds_improved"]}/{best["folds"]} | {chosen} | {unidentifiable} | '
            f'{str(report["explained"]).lower()} |')


def main():
    """Run the four analyses and print the table."""
    recording, _ = read_recording(os.path.join(ROOT, 'bags', 'table1'))
    unloading = approached_by_unloading(recording)
    print('| data | baseline LOO RMSE [mm] | noise floor [mm] | best candidate [95 % CI] | '
          'its LOO RMSE [mm] | points improved | claimed | unidentifiable | explained |')
    print('|---|---|---|---|---|---|---|---|---|')
    print(row('Table I as recorded (loading)',
              report_dict(discover(recording, ArmParams()))))
    print(row('... with 1 mm tracker sigma assumed',
              report_dict(discover(recording, ArmParams(), tracker_noise=1e-3))))
    report = report_dict(discover(unloading, ArmParams(), tracker_noise=1e-3))
    print(row('approached by unloading, 1 mm assumed', report))
    friction = next(c for c in report['candidates'] if c['name'] == 'tendon_friction')
    print(f'\nfriction if every point was approached by unloading: mu = '
          f'{friction["parameters"]["mu"]:.3g}, LOO RMSE {friction["heldout_rmse_m"] * 1e3:.2f}'
          f' mm, {friction["folds_improved"]}/{friction["folds"]} points improved')


if __name__ == '__main__':
    main()
