"""
softarm discover and calibrate on SYNTHETIC 3-D time series with no holds (issue 22).

Smooth 3-tendon controller recordings of i_support_3t go through the planar time-series
stages: per-tendon effects named by their tendon, base_tilt with two angles, a stiffness
calibration from a staircase that predicts an unseen smooth trajectory.
"""
import dataclasses
import json
import os

import numpy as np
import pytest
from softarm_model.bag import read_recording, write_recording
from softarm_model.cli import main
from softarm_model.model import load_params, save_params, StiffnessLaw

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
I_SUPPORT = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
PLANAR = os.path.join(ROOT, 'config', 'softarm.yaml')
# 40 s of smooth band-limited tensions on all three tendons: no static holds.
CONTROLLER = ('--profile', 'controller', '--duration', '40')
SIGMA = np.sqrt(3) * 0.0005     # the simulated tracker noise (0.5 mm per axis), 3-D RMS


def _simulate(directory, name, *args, params=I_SUPPORT):
    out = str(directory / name)
    assert main(['simulate', '--out', out, '--params', params, *args]) == 0
    recording, _ = read_recording(out, tendon_names=load_params(params).tendon_names)
    assert recording.synthetic and recording.description.startswith('SYNTHETIC')
    return out


def _discover(bag, *args, params=I_SUPPORT, out=None):
    out = out or bag + '_discover'
    assert main(['discover', bag, '--params', params, '--out', out, '--no-plots', *args]) == 0
    with open(os.path.join(out, 'report.json'), encoding='utf-8') as stream:
        report = json.load(stream)
    assert report['synthetic']
    assert report['holds'] == 0 or params == PLANAR     # the 3-D bags here have no holds
    return report


def _unmeasured(bag):
    """Write ``bag`` again without tracker orientation (a position-only tracker)."""
    recording, _ = read_recording(bag, tendon_names=load_params(I_SUPPORT).tendon_names)
    recording = dataclasses.replace(recording, tip_phi=np.full_like(recording.tip_phi, np.nan),
                                    tip_quaternion=None)
    out = write_recording(recording, bag + '_positions')
    again, _ = read_recording(out, tendon_names=load_params(I_SUPPORT).tendon_names)
    assert again.metadata['custom_data']['softarm.tracker_orientation'] == 'unmeasured'
    assert again.tip_quaternion is None and np.all(np.isnan(again.tip_phi))
    assert again.synthetic and again.description.startswith('SYNTHETIC')
    return out


def _within(entry, name, want, rel=0.3):
    """Check a report entry's parameter ``name``: within ``rel`` of ``want``, in ci95."""
    got, (lo, hi) = entry['parameters'][name], entry['ci95'][name]
    assert got == pytest.approx(want, rel=rel), (name, got, want)
    assert lo < want < hi, (name, lo, want, hi)


def test_a_tendon_bias_is_claimed_on_its_tendon(tmp_path):
    """0.4 N lost on tendon_2 only: claimed as tendon_bias of tendon_2, at the noise floor."""
    bag = _simulate(tmp_path, 'bias', *CONTROLLER, '--seed', '1', '--effect',
                    'tendon_bias.tendon_2=0.4')
    report = _discover(bag)
    [found] = report['selected_effects']
    assert found['name'] == 'tendon_bias' and found['tendon'] == 'tendon_2'
    assert list(found['parameters']) == ['bias_n']
    _within(found, 'bias_n', 0.4)
    floor = report['noise_floor_m']
    assert floor == pytest.approx(SIGMA, rel=0.1)
    assert report['baseline']['heldout_rmse_m'] > 3 * floor
    assert report['after']['heldout_rmse_m'] <= 1.1 * floor
    assert report['explained'] and report['tracker_faults']['outliers'] == 0
    # The whole 3-D catalog was tried: each registry effect once, the per-tendon ones once
    # per tendon (tendon_gain: all but the first, the reference of the gains).
    tried = [(c['name'], c.get('tendon')) for c in report['candidates']]
    assert len(set(tried)) == len(tried)
    per_tendon = {t for t in tried if t[1] is not None}
    assert per_tendon == {('tendon_bias', 'tendon_1'), ('tendon_bias', 'tendon_2'),
                          ('tendon_bias', 'tendon_3'), ('tendon_gain', 'tendon_2'),
                          ('tendon_gain', 'tendon_3')}
    assert {'tendon_friction', 'tip_payload', 'sensor_offset', 'base_tilt', 'time_offset',
            'viscoelastic_lag', 'tension_offset', 'stiffness_scale',
            'tracker_registration'} == {t[0] for t in tried if t[1] is None}
    by_label = dict(zip(tried, report['candidates']))
    assert by_label[('tendon_bias', 'tendon_2')].get('selected')
    assert len(by_label[('tracker_registration', None)]['parameters']) == 6
    # The file written carries the bias on tendon_2 alone.
    updated = load_params(report['params_updated'])
    assert [(t.name, t.bias, t.gain) for t in updated.tendons] == [
        ('tendon_1', 0.0, 1.0), ('tendon_2', found['parameters']['bias_n'], 1.0),
        ('tendon_3', 0.0, 1.0)]


def test_base_tilt_in_3d_is_two_angles(tmp_path):
    """Gravity turned by the rotation vector (0, 0.05, 0.08): both angles recovered."""
    bag = _simulate(tmp_path, 'tilt', *CONTROLLER, '--seed', '2', '--effect',
                    'base_tilt=0.08,0.05')
    report = _discover(bag)
    [found] = report['selected_effects']
    assert found['name'] == 'base_tilt' and 'tendon' not in found
    assert list(found['parameters']) == ['angle_rad', 'angle_y_rad']
    _within(found, 'angle_rad', 0.08)
    _within(found, 'angle_y_rad', 0.05)
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    assert report['baseline']['heldout_rmse_m'] > 1.5 * report['noise_floor_m']
    assert report['explained']
    written = load_params(report['params_updated'])
    assert (written.base_tilt, written.base_tilt_y) == pytest.approx(
        (found['parameters']['angle_rad'], found['parameters']['angle_y_rad']), abs=1e-12)


@pytest.mark.parametrize('faults', [(), ('--outliers', '0.01')], ids=['clean', 'outliers'])
def test_clean_controller_recording_claims_nothing(tmp_path, faults):
    """Noise alone (and 1 % tracker spikes, screened in time): nothing claimed, explained."""
    bag = _simulate(tmp_path, 'clean', *CONTROLLER, '--seed', '3', *faults)
    report = _discover(bag)
    assert report['selected_effects'] == [] and report['explained']
    assert not any(c['claimable'] for c in report['candidates'])
    assert len(report['candidates']) == 14        # 9 registry effects, 5 per-tendon
    assert report['after'] == report['baseline']
    assert report['baseline']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    assert report['noise_floor_m'] == pytest.approx(SIGMA, rel=0.1)
    faults_found = report['tracker_faults']
    if faults:
        # 1 % of ~1950 poses are spikes of 5-30 mm: found, and no more than those.
        assert 0.007 * faults_found['samples'] < faults_found['outliers'] \
            <= 0.012 * faults_found['samples']
    else:
        assert faults_found['outliers'] <= 0.005 * faults_found['samples']


def test_staircase_calibration_predicts_an_unseen_smooth_trajectory(tmp_path):
    """
    Calibrate on a staircase of an arm with other EI/AE laws; score an unseen smooth run.

    The calibrated file predicts the controller trajectory as well as the true arm does
    (at the noise floor); the nominal file is several floors off.
    """
    given = load_params(I_SUPPORT)
    truth_file = str(tmp_path / 'truth.yaml')
    save_params(given.replace(
        ei=StiffnessLaw((0.0018, 0.02), given.ei.calibrated_range),
        ae=StiffnessLaw(tuple(0.7 * c for c in given.ae.coefficients),
                        given.ae.calibrated_range)), truth_file)
    stairs = _simulate(tmp_path, 'stairs', '--profile', 'antagonistic', '--steps', '3',
                       '--hold', '4', '--ramp', '1.5', '--high', '8', '--seed', '4',
                       params=truth_file)
    calibrated = str(tmp_path / 'cal' / 'params.yaml')
    assert main(['calibrate', stairs, '--params', I_SUPPORT, '--out', calibrated]) == 0
    with open(os.path.join(tmp_path, 'cal', 'calibration.json'), encoding='utf-8') as stream:
        calibration = json.load(stream)
    assert calibration['kind'] == 'time_series' and calibration['synthetic']
    fitted = calibration['parameters']
    for name, want in (('ei_coef_1', 0.0018), ('ei_coef_0', 0.02), ('ae_law_scale', 0.7)):
        lo, hi = fitted[name]['ci95']
        assert lo < want < hi, (name, fitted[name])
    assert calibration['heldout_error_m'][0]['rms'] <= 1.1 * calibration['noise_floor_m']

    smooth = _simulate(tmp_path, 'smooth', *CONTROLLER, '--seed', '5', params=truth_file)
    scores = {}
    for name, params in (('calibrated', calibrated), ('truth', truth_file),
                         ('nominal', I_SUPPORT)):
        scores[name] = _discover(smooth, '--max-effects', '0', '--effects', 'stiffness_scale',
                                 params=params, out=str(tmp_path / f'score_{name}'))
    floor = scores['calibrated']['noise_floor_m']
    heldout = {k: r['baseline']['heldout_rmse_m'] for k, r in scores.items()}
    assert heldout['calibrated'] <= 1.1 * floor
    assert heldout['calibrated'] <= 1.01 * heldout['truth']
    assert heldout['nominal'] > 3 * floor
    # Scaling EI helps the nominal file, not the calibrated one.
    [nominal], [good] = scores['nominal']['candidates'], scores['calibrated']['candidates']
    assert nominal['claimable'] and not good['claimable']
    # On the calibrated file the coarse fit of ei_scale removes next to nothing, so it is
    # screened out before the held-out blocks (discover's 3-D screen).
    assert good['screened_rms_m'] < 0.05e-3 and good['parameters']['ei_scale'] is None


def test_tension_names_not_the_params_tendons_are_one_line(tmp_path, capsys):
    """A 3-tendon bag with the default planar params, and a planar bag with 3-D params."""
    spatial = _simulate(tmp_path, 'spatial', *CONTROLLER[:2], '--duration', '5')
    planar = _simulate(tmp_path, 'planar', '--duration', '4', params=PLANAR)
    three, two = ['tendon_1', 'tendon_2', 'tendon_3'], ['tendon_1', 'tendon_2']
    capsys.readouterr()
    for bag, params, names in ((spatial, [], (three, two)),
                               (planar, ['--params', I_SUPPORT], (two, three))):
        for command, out in (('discover', ['--out', bag + '_d']),
                             ('calibrate', ['--out', bag + '_c/params.yaml'])):
            assert main([command, bag, *params, *out]) == 1
            err = capsys.readouterr().err
            assert err.strip() == (f"softarm {command}: error: the bag's tensions name the "
                                   f'tendons {names[0]}, the params {names[1]}: give the '
                                   'params file of the arm recorded')
            assert not os.path.exists(bag + '_d') and not os.path.exists(bag + '_c')


def test_two_tendon_biases_on_a_position_only_bag(tmp_path):
    """
    No tracker orientation: biases on two tendons are still found, on distinct entries.

    With every tendon taut, the bending sees the biases only up to a common part (equal
    losses on all three tendons only compress the arm): what is claimed differs from the
    truth by the same amount on each tendon.
    """
    truth = np.array([0.3, 0.0, 0.4])
    bag = _unmeasured(_simulate(tmp_path, 'biases', *CONTROLLER, '--seed', '8', '--effect',
                                'tendon_bias.tendon_1=0.3', '--effect',
                                'tendon_bias.tendon_3=0.4'))
    report = _discover(bag, '--effects', 'tendon_bias', '--max-effects', '2')
    # One candidate per tendon, each named by its tendon; none of them is another's.
    assert [(c['name'], c['tendon']) for c in report['candidates']] == \
        [('tendon_bias', f'tendon_{j}') for j in (1, 2, 3)]
    chosen = report['selected_effects']
    assert len(chosen) == 2 and all(e['name'] == 'tendon_bias' for e in chosen)
    tendons = [e['tendon'] for e in chosen]
    assert len(set(tendons)) == 2
    for stage in report['later_stages']:
        for candidate in stage:
            assert len(candidate['model_parameters']) == 2     # two labels, not one
    found = np.zeros(3)
    for effect in chosen:
        found[int(effect['tendon'][-1]) - 1] = effect['parameters']['bias_n']
    common = np.mean(found - truth)
    np.testing.assert_allclose(found - truth, common, atol=0.02)
    # Scored on positions only, at the floor.
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    assert report['baseline']['heldout_rmse_m'] > 3 * report['noise_floor_m']
    assert report['explained']


def test_position_only_bag_is_discovered_on_positions(tmp_path):
    """``softarm.tracker_orientation: unmeasured``: the whole catalog runs, the bias found."""
    bag = _unmeasured(_simulate(tmp_path, 'bias', *CONTROLLER, '--seed', '6', '--effect',
                                'tendon_bias.tendon_2=0.4'))
    report = _discover(bag)
    [found] = report['selected_effects']
    assert (found['name'], found['tendon']) == ('tendon_bias', 'tendon_2')
    _within(found, 'bias_n', 0.4)
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    assert report['explained'] and len(report['candidates']) == 14


def test_planar_report_is_unchanged(tmp_path):
    """A planar arm: no per-tendon candidates, no ``tendon`` keys, base_tilt one angle."""
    bag = _simulate(tmp_path, 'planar', '--duration', '30', '--seed', '7', '--effect',
                    'base_tilt=0.06', params=PLANAR)
    report = _discover(bag, params=PLANAR)
    [found] = report['selected_effects']
    assert found['name'] == 'base_tilt' and list(found['parameters']) == ['angle_rad']
    _within(found, 'angle_rad', 0.06)
    assert not any('tendon' in entry for entry in report['selected_effects'] +
                   report['candidates'])
    assert [c['name'] for c in report['candidates']] == [
        'tendon_friction', 'tip_payload', 'sensor_offset', 'base_tilt', 'time_offset',
        'viscoelastic_lag', 'tension_offset', 'stiffness_scale', 'tracker_registration']
    tilt = report['candidates'][3]
    assert list(tilt['parameters']) == list(tilt['ci95']) == ['angle_rad']
    assert len(report['candidates'][-1]['parameters']) == 3
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
