"""report.json and calibration.json stay as they were before the typed results (golden runs)."""
import json
import math
import os

import numpy as np
import pytest
from softarm_model import cli
from softarm_model.analysis.simulate import hold_profile, Noise, simulate, sweep_levels
from softarm_model.bag import write_recording
from softarm_model.model import ArmParams, StiffnessLaw

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data')
# Paths of the run and its wall time differ from run to run.
VARYING = {'seconds', 'bag', 'params_file', 'params_updated', 'path', 'params_in', 'params_out'}


def _differences(golden, got, where=''):
    """
    List where ``got`` differs from ``golden``: keys, lengths, strings, numbers (1e-4).

    Numbers to 1e-4 relative: a solve converged within its tolerance (a warm start that stops
    elsewhere inside it) moves statistics of small differences, a paired z, by about 1e-5.
    """
    if isinstance(golden, dict) and isinstance(got, dict):
        if set(golden) != set(got):
            return [f'{where}: keys {sorted(set(golden) ^ set(got))}']
        return [d for k in golden if k not in VARYING
                for d in _differences(golden[k], got[k], f'{where}/{k}')]
    if isinstance(golden, list) and isinstance(got, list):
        if len(golden) != len(got):
            return [f'{where}: {len(got)} items, golden {len(golden)}']
        return [d for i, (a, b) in enumerate(zip(golden, got))
                for d in _differences(a, b, f'{where}[{i}]')]
    if isinstance(golden, float) and isinstance(got, (int, float)) and \
            not isinstance(got, bool):
        same = math.isclose(golden, got, rel_tol=1e-4, abs_tol=1e-12) or \
            (math.isinf(golden) and golden == got)
        return [] if same else [f'{where}: {got!r}, golden {golden!r}']
    return [] if golden == got and type(golden) is type(got) else \
        [f'{where}: {got!r}, golden {golden!r}']


def _golden(name):
    with open(os.path.join(DATA, f'report_{name}.json'), encoding='utf-8') as stream:
        return json.load(stream)


def test_discover_report_json_is_unchanged(tmp_path):
    """A tension offset found: every key and value of report.json as before."""
    recording = simulate(ArmParams(tension_bias=0.8),
                         *hold_profile(sweep_levels(0.3, 10.5, 4), hold_s=2.0, ramp_s=0.5),
                         noise=Noise(), seed=5, description='SYNTHETIC golden',
                         start_time=100.0)
    write_recording(recording, str(tmp_path / 'bag'))
    assert cli.main(['discover', str(tmp_path / 'bag'), '--out', str(tmp_path / 'out'),
                     '--no-plots']) == 0
    with open(tmp_path / 'out' / 'report.json', encoding='utf-8') as stream:
        report = json.load(stream)
    assert [e['name'] for e in report['selected_effects']] == ['tension_offset']
    assert report['selected_effects'][0]['parameters']['bias_n'] == pytest.approx(0.8, abs=0.05)
    assert _differences(_golden('discover'), report) == []


def test_calibrate_report_json_is_unchanged(tmp_path):
    """Two-marker holds, AE of degree 2: every key and value of calibration.json as before."""
    truth = ArmParams(ei=StiffnessLaw((0.0022, 0.02)), ae=StiffnessLaw((4.0, 30.0, 90.0)))
    stamps, tensions = hold_profile(np.linspace(1.4, 11.0, 8), hold_s=1.5, ramp_s=0.5)
    write_recording(simulate(truth, stamps, tensions, seed=1, start_time=1000.0, markers=2),
                    str(tmp_path / 'bag'))
    assert cli.main(['calibrate', str(tmp_path / 'bag'), '--out', str(tmp_path / 'p.yaml'),
                     '--ae-law', '2', '--no-plot']) == 0
    with open(tmp_path / 'calibration.json', encoding='utf-8') as stream:
        report = json.load(stream)
    assert report['EI']['coefficients'][1] == pytest.approx(0.02, rel=0.05)
    assert _differences(_golden('calibrate'), report) == []
