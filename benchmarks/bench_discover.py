"""
Benchmark ``softarm discover`` on 2-minute SYNTHETIC bags (about 6,000 tracker poses).

Planar: a staircase with two effects (tendon friction and a tip payload), so both stages
of the candidate search run: the slowest common case. 3-D (issue 22): the 3-tendon
I-Support file on a smooth controller trajectory with no holds, with tendon friction and a
0.4 N loss on tendon_2, against the 3-D catalog (per-tendon candidates too). For each:
the analysis time (in process, after the numba cache is warm) and the wall time of the
whole command (a fresh process: bag reading, analysis, report, plots), in the same run.

    .venv/bin/python benchmarks/bench_discover.py [--only planar|3d]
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
from softarm_model.model import ArmParams, load_params

BUDGET_S = 30.0      # planar, the whole command
BUDGET_3D_S = 20.0   # 3-D, the whole command (issue 22)
HERE = os.path.dirname(os.path.abspath(__file__))
I_SUPPORT_3T = os.path.join(HERE, '..', 'config', 'i_support_3t.yaml')


def recording(duration_s):
    """Make a SYNTHETIC sweep recording of about ``duration_s`` with two effects on."""
    cycles = max(1, round(duration_s / 60.0))
    levels = sweep_levels(0.3, 10.5, 8, cycles=cycles)
    stamps, tensions = hold_profile(levels, hold_s=3.0, ramp_s=1.0)
    truth = ArmParams(mu=0.08, payload_mass=0.02)
    return simulate(truth, stamps, tensions, noise=Noise(), seed=7,
                    description='SYNTHETIC benchmark: tendon_friction=0.08, tip_payload=0.02')


def _command(bag, out, *extra):
    """Return the wall time of ``softarm discover BAG`` in a fresh process."""
    softarm = os.path.join(os.path.dirname(sys.executable), 'softarm')
    start = time.perf_counter()
    subprocess.run([softarm, 'discover', bag, '--out', out, *extra], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def _chosen(report):
    return ', '.join(f'{e["name"]}{"." + e["tendon"] if "tendon" in e else ""}='
                     f'{list(e["parameters"].values())[0]:.4g}'
                     for e in report['selected_effects']) or 'none'


def planar(args, tmp):
    """Time the planar analysis and command."""
    rec = recording(args.duration)
    print(f'planar SYNTHETIC recording: {rec.tracker_stamps[-1] - rec.tracker_stamps[0]:.0f} '
          f's, {rec.tracker_stamps.size} tracker poses, {rec.tension_stamps.size} tension '
          'samples')
    discover(rec.subset(slice(0, 200)), ArmParams(), max_effects=0)   # warm numba caches
    start = time.perf_counter()
    report = report_dict(discover(rec, ArmParams()))
    analysis = time.perf_counter() - start
    print(f'  analysis (in process): {analysis:.1f} s, {report["evaluations"]} batch '
          f'predictions; selected: {_chosen(report)}; explained: {report["explained"]}')
    bag = os.path.join(tmp, 'planar_bag')
    write_recording(rec, bag)
    out = os.path.join(tmp, 'planar_out')
    command = _command(bag, out)
    with open(os.path.join(out, 'report.json'), encoding='utf-8') as stream:
        assert json.load(stream)['samples'] == report['samples']
    print(f'  softarm discover BAG --out DIR (fresh process, with plots): {command:.1f} s '
          f'(budget {BUDGET_S:.0f} s: {"met" if command <= BUDGET_S else "NOT met"})')


def spatial(args, tmp):
    """Time the 3-D analysis and command on a bag made by ``softarm simulate``."""
    from softarm_model.bag import read_recording
    from softarm_model.cli import main as cli
    bag = os.path.join(tmp, 'bag3d')
    assert cli(['simulate', '--params', I_SUPPORT_3T, '--profile', 'controller',
                '--duration', f'{args.duration:g}', '--effect', 'tendon_friction=0.1',
                '--effect', 'tendon_bias.tendon_2=0.4', '--seed', '7', '--quiet',
                '--out', bag]) == 0
    params = load_params(I_SUPPORT_3T)
    rec, _ = read_recording(bag, tendon_names=params.tendon_names)
    print(f'3-D SYNTHETIC recording (3 tendons, controller, no holds): '
          f'{rec.tracker_stamps[-1] - rec.tracker_stamps[0]:.0f} s, '
          f'{rec.tracker_stamps.size} tracker poses; true tendon_friction=0.1, '
          'tendon_bias.tendon_2=0.4')
    discover(rec.subset(slice(0, 200)), params, max_effects=0)   # warm numba caches
    start = time.perf_counter()
    report = report_dict(discover(rec, params))
    analysis = time.perf_counter() - start
    print(f'  analysis (in process): {analysis:.1f} s, {report["evaluations"]} batch '
          f'predictions; selected: {_chosen(report)}; explained: {report["explained"]}')
    command = _command(bag, os.path.join(tmp, 'out3d'), '--params', I_SUPPORT_3T)
    print(f'  softarm discover BAG --params config/i_support_3t.yaml (fresh process, with '
          f'plots): {command:.1f} s (target {BUDGET_3D_S:.0f} s: '
          f'{"met" if command <= BUDGET_3D_S else "NOT met"})')


def main():
    """Time the analyses and the commands; print the figures against their budgets."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=120.0, help='recording length [s]')
    parser.add_argument('--only', choices=('planar', '3d'), help='run one of the two')
    args = parser.parse_args()
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
    with tempfile.TemporaryDirectory() as tmp:
        if args.only != '3d':
            planar(args, tmp)
        if args.only != 'planar':
            spatial(args, tmp)


if __name__ == '__main__':
    main()
