"""
Benchmark ``softarm discover`` on a 2-minute SYNTHETIC bag (about 6,000 tracker poses).

The bag holds two effects (tendon friction and a tip payload), so both stages of the
candidate search run: the slowest common case. Prints the analysis time (in process, after
the numba cache is warm) and the wall time of the whole command (a fresh process: bag
reading, analysis, report, plots). Run:

    .venv/bin/python benchmarks/bench_discover.py
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from softarm_model.analysis.discover import discover
from softarm_model.analysis.simulate import hold_profile, Noise, simulate, sweep_levels
from softarm_model.bag import write_recording
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams

BUDGET_S = 30.0


def recording(duration_s):
    """Make a SYNTHETIC sweep recording of about ``duration_s`` with two effects on."""
    cycles = max(1, round(duration_s / 60.0))
    levels = sweep_levels(0.3, 10.5, 8, cycles=cycles)
    stamps, tensions = hold_profile(levels, hold_s=3.0, ramp_s=1.0)
    truth = ArmParams(mu=0.08, payload_mass=0.02)
    return simulate(truth, stamps, tensions, noise=Noise(), seed=7,
                    description='SYNTHETIC benchmark: tendon_friction=0.08, tip_payload=0.02')


def main():
    """Time the analysis and the command; print the figures against the 30 s budget."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=120.0, help='recording length [s]')
    args = parser.parse_args()
    rec = recording(args.duration)
    print(f'SYNTHETIC recording: {rec.tracker_stamps[-1] - rec.tracker_stamps[0]:.0f} s, '
          f'{rec.tracker_stamps.size} tracker poses, {rec.tension_stamps.size} tension samples')
    discover(rec.subset(slice(0, 200)), ArmParams(), max_effects=0)   # warm numba caches
    start = time.perf_counter()
    report = report_dict(discover(rec, ArmParams()))
    analysis = time.perf_counter() - start
    chosen = ', '.join(f'{e["name"]}={list(e["parameters"].values())[0]:.4g}'
                       for e in report['selected_effects']) or 'none'
    print(f'analysis (in process): {analysis:.1f} s, {report["evaluations"]} batch '
          f'predictions; selected: {chosen}; explained: {report["explained"]}')
    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, 'bench_bag')
        write_recording(rec, bag)
        out = os.path.join(tmp, 'out')
        softarm = os.path.join(os.path.dirname(sys.executable), 'softarm')
        start = time.perf_counter()
        subprocess.run([softarm, 'discover', bag, '--out', out], check=True,
                       stdout=subprocess.DEVNULL)
        command = time.perf_counter() - start
        with open(os.path.join(out, 'report.json'), encoding='utf-8') as stream:
            assert json.load(stream)['samples'] == report['samples']
    print(f'softarm discover BAG --out DIR (fresh process, with plots): {command:.1f} s '
          f'(budget {BUDGET_S:.0f} s: {"met" if command <= BUDGET_S else "NOT met"})')


if __name__ == '__main__':
    main()
