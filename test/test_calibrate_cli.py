"""End to end: SYNTHETIC bag -> ``softarm calibrate`` -> params.yaml -> ``softarm replay``."""
from dataclasses import replace
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import chi2
from softarm_model.analysis.simulate import hold_profile, simulate, sweep_levels
from softarm_model.bag import write_recording
from softarm_model.cli import main
from softarm_model.model import ArmParams, load_params, save_params, StiffnessLaw
import yaml

TRUTH = ArmParams(ei=StiffnessLaw((0.0022, 0.02)), ae=StiffnessLaw((4.0, 30.0, 90.0)))
LEVELS = np.linspace(1.4, 11.0, 10)


def write_bag(path, levels=LEVELS, seed=1, **kwargs):
    """Write a SYNTHETIC bag of holds (1.5 s each) of the TRUTH arm; return its path."""
    stamps, tensions = hold_profile(levels, hold_s=1.5, ramp_s=0.5)
    rec = simulate(TRUTH, stamps, tensions, seed=seed, start_time=1000.0, **kwargs)
    write_recording(rec, str(path))
    return str(path)


@pytest.fixture(scope='module')
def calibrated(tmp_path_factory):
    """Calibrate one bag with markers, from a params file that carries a node key."""
    root = tmp_path_factory.mktemp('calibrate')
    bag = write_bag(root / 'bag', markers=4)
    given = root / 'given.yaml'
    save_params(ArmParams(), given, extra={'markers.max_rate': 12.5,
                                           'frame_id': 'arm_base'})
    out = root / 'params.yaml'
    code = main(['calibrate', bag, '--params', str(given), '--out', str(out), '--ae-law', '2'])
    assert code == 0
    with open(root / 'calibration.json', encoding='utf-8') as stream:
        report = json.load(stream)
    return root, bag, out, report


def test_params_file_carries_the_laws_and_keeps_other_keys(calibrated):
    """The YAML loads as ArmParams with the reported laws; the node's own keys survive."""
    root, _, out, report = calibrated
    params = load_params(out)
    assert params.ei.coefficients == pytest.approx(report['EI']['coefficients'], rel=1e-12)
    assert params.ae.coefficients == pytest.approx(report['AE']['coefficients'], rel=1e-12)
    assert params.ei.calibrated_range == pytest.approx(report['EI']['calibrated_range'])
    assert params.ei.calibrated_range == pytest.approx((1.4, 11.0), abs=0.05)
    with open(out, encoding='utf-8') as stream:
        text = stream.read()
    assert text.startswith('# Stiffness laws calibrated') and 'SYNTHETIC' in text
    node = yaml.safe_load(text)['/**/softarm_shape']['ros__parameters']
    assert node['markers'] == {'max_rate': 12.5} and node['frame_id'] == 'arm_base'
    assert report['synthetic'] is True and report['method'] == 'two-stage'
    assert os.path.getsize(root / 'calibration.png') > 10000
    with open(root / 'calibration.md', encoding='utf-8') as stream:
        assert 'SYNTHETIC DATA' in stream.read()


def test_laws_recovered_and_heldout_error_at_noise_floor(calibrated):
    """The true coefficients lie in the reported 99.9 % region; held-out error is the noise."""
    _, _, _, report = calibrated
    for name, law in (('EI', TRUTH.ei), ('AE', TRUTH.ae)):
        diff = np.array(report[name]['coefficients']) - law.coefficients
        distance = diff @ np.linalg.inv(report[name]['covariance']) @ diff
        assert distance < chi2.ppf(0.999, diff.size)
        assert len(report[name]['ci95']) == diff.size
    held = report['heldout']
    assert held['before']['rms'] > 3 * held['noise_floor_m']
    assert held['after']['rms'] < 1.15 * held['noise_floor_m']


def test_replay_reproduces_the_reported_error(calibrated):
    """``softarm replay`` with the written params reports the calibrated error exactly."""
    root, bag, out, report = calibrated
    code = main(['replay', bag, '--params', str(out), '--out', str(root / 'replay'),
                 '--no-plots'])
    assert code == 0
    with open(root / 'replay' / 'replay.json', encoding='utf-8') as stream:
        replayed = json.load(stream)
    after = report['in_sample'][0]['after']
    for key in ('mean', 'rms', 'p95', 'max'):
        assert replayed['tip_error_m'][key] == pytest.approx(after[key], rel=1e-9)
    assert replayed['samples'] == after['samples']
    # And that error is the tracker noise: sqrt(3) x 0.5 mm per axis, within 10 %.
    assert replayed['tip_error_m']['rms'] == pytest.approx(np.sqrt(3) * 0.0005, rel=0.1)


def test_joint_method_and_constant_laws(tmp_path):
    """The joint fit and the simplest forms run from the command line too."""
    bag = write_bag(tmp_path / 'bag', seed=2)
    out = tmp_path / 'joint.yaml'
    assert main(['calibrate', bag, '--out', str(out), '--method', 'joint', '--ae-law', '2',
                 '--no-plot']) == 0
    with open(tmp_path / 'calibration.json', encoding='utf-8') as stream:
        report = json.load(stream)
    assert report['method'] == 'joint'
    assert report['heldout']['after']['rms'] < 1.15 * report['heldout']['noise_floor_m']
    flat = tmp_path / 'flat.yaml'
    assert main(['calibrate', bag, '--out', str(flat), '--ei-law', 'constant',
                 '--ae-law', 'constant', '--report-dir', str(tmp_path / 'flat'),
                 '--no-plot']) == 0
    params = load_params(flat)
    assert len(params.ei.coefficients) == 1 and len(params.ae.coefficients) == 1
    with open(tmp_path / 'flat' / 'calibration.json', encoding='utf-8') as stream:
        flat_report = json.load(stream)
    # A constant EI cannot follow a stiffening arm: the linear law predicts better.
    assert flat_report['heldout']['after']['rms'] > 3 * report['heldout']['after']['rms']


def test_existing_output_is_not_overwritten(tmp_path, capsys):
    """--out that exists is kept unless --force is given."""
    bag = write_bag(tmp_path / 'bag', seed=3)
    out = tmp_path / 'params.yaml'
    out.write_text('keep me\n')
    assert main(['calibrate', bag, '--out', str(out), '--ae-law', '2']) == 1
    assert 'pass --force' in capsys.readouterr().err
    assert out.read_text() == 'keep me\n'


@pytest.mark.parametrize('levels, options, message', [
    ([2.0, 5.0, 8.0], [], r'3 usable static holds; EI degree 1 and AE degree 5 with one '
                          r'trial held out need at least 7'),
    (sweep_levels(2.0, 10.0, 5), [],
     r'AE law of degree 5 needs trials at 6 or more distinct T1 \+ T2 levels, the data have 5'),
])
def test_unsupported_data_fail_clearly(tmp_path, levels, options, message):
    """Too few holds or levels: exit 1, a message naming what is missing, no files."""
    bag = write_bag(tmp_path / 'bag', levels=levels)
    out = tmp_path / 'params.yaml'
    run = subprocess.run([sys.executable, '-m', 'softarm_model.cli', 'calibrate', bag,
                          '--out', str(out), *options], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 1
    assert 'Traceback' not in run.stderr
    assert run.stderr.startswith('softarm calibrate: error: ')
    assert re.search(message, run.stderr), run.stderr
    assert not out.exists() and not (tmp_path / 'calibration.json').exists()


def test_bag_without_tracker_names_the_topic(tmp_path, capsys):
    """No tracker stream: the error names the missing topic and nothing is written."""
    stamps, tensions = hold_profile(LEVELS, hold_s=1.5, ramp_s=0.5)
    rec = simulate(TRUTH, stamps, tensions, seed=4, start_time=1000.0)
    rec = replace(rec, tracker_stamps=np.zeros(0), tip=np.zeros((0, 3)), tip_phi=np.zeros(0))
    bag = str(tmp_path / 'bag')
    write_recording(rec, bag)
    out = tmp_path / 'params.yaml'
    assert main(['calibrate', bag, '--out', str(out)]) == 1
    assert '/tracker/tip_pose' in capsys.readouterr().err
    assert not out.exists()


TABLE1 = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'bags',
                      'table1')


def test_measured_table1_single_poses_need_a_noise_level(tmp_path, capsys):
    """The paper's Table I (MEASURED, one pose per hold): no scatter, so say what to give."""
    out = tmp_path / 'params.yaml'
    assert main(['calibrate', TABLE1, '--out', str(out), '--ae-law', '1']) == 1
    err = capsys.readouterr().err
    assert 'single tracker sample' in err and '--tracker-sigma' in err and 'table1' in err
    assert not out.exists()


def test_measured_table1_agrees_with_the_paper_ei_law(tmp_path):
    """Eight measured points give an EI line whose interval holds eq. (35)'s 0.0013 T + 0.025."""
    out = tmp_path / 'params.yaml'
    assert main(['calibrate', TABLE1, '--out', str(out), '--ae-law', '1',
                 '--tracker-sigma', '0.002', '--no-plot']) == 0
    with open(tmp_path / 'calibration.json', encoding='utf-8') as stream:
        report = json.load(stream)
    assert report['synthetic'] is False and len(report['trials']) == 8
    (slope_lo, slope_hi), (icpt_lo, icpt_hi) = report['EI']['ci95']
    assert slope_lo < 0.0013 < slope_hi and icpt_lo < 0.025 < icpt_hi
    # Most measured tips are longer than any finite AE explains: AE runs to its bound, and
    # every trial's AE interval is open above. The paper's fifth-order AE is not testable here.
    at_bound = [t for t in report['trials']
                if any('AE not observable' in n for n in t['poorly_determined'])]
    assert len(at_bound) >= 4
    assert all(t['AE_ci95'][1] is None for t in report['trials'])
