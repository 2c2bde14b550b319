"""
softarm discover on SYNTHETIC recordings and on the measured Table I points.

Recordings with undeclared catalog effects, clean ones and effects outside the catalog.
"""
import functools
import json
import math
import os

import numpy as np
import pytest

from softarm_model import cli
from softarm_model.analysis import residuals
from softarm_model.analysis.discover import denoised_tensions, discover
from softarm_model.analysis.recording import predict
from softarm_model.analysis.simulate import (creep, hold_profile, Noise, out_of_plane, simulate,
                                             sweep_levels)
from softarm_model.bag import read_recording, write_recording
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams, EFFECTS, load_params

PAPER = ArmParams()
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TABLE1 = os.path.join(ROOT, 'bags', 'table1')


def profile(kind):
    """Make the stamps and tensions of a short test profile, about 30-40 s long."""
    if kind == 'single':        # tendon_1 up and down, tendon_2 slack
        return hold_profile(sweep_levels(0.3, 10.5, 6), hold_s=2.0, ramp_s=1.0)
    if kind == 'fast':          # the same with quicker ramps
        return hold_profile(sweep_levels(0.3, 10.5, 6), hold_s=2.0, ramp_s=0.5)
    if kind == 'antagonistic':  # bend to +y, back, then to -y and back
        one = np.array([0.3, 3.0, 6.0, 9.0, 6.0, 3.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3])
        two = np.array([0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 3.0, 6.0, 9.0, 6.0, 3.0, 0.3])
        return hold_profile(one, hold_s=2.0, ramp_s=1.0, second=two)
    raise ValueError(kind)


# Each catalog effect at a realistic magnitude, on varied profiles and noise levels.
CASES = {
    'tendon_friction': (0.12, 'single', Noise()),
    'tip_payload': (0.03, 'single', Noise(tracker_m=0.001)),
    'sensor_offset': (0.006, 'antagonistic', Noise()),
    'base_tilt': (0.06, 'antagonistic', Noise(tension_n=0.05)),
    'time_offset': (0.1, 'fast', Noise(tracker_rate_hz=100.0)),
    'viscoelastic_lag': (0.5, 'single', Noise()),
    'tension_offset': (0.8, 'single', Noise(tension_n=0.02)),
    'stiffness_scale': (1.2, 'antagonistic', Noise()),
}
CLEAN = {
    'single, noisy tensions': (1, 'single', Noise(tension_n=0.05, tracker_m=0.0005)),
    'antagonistic, 1 mm tracker': (2, 'antagonistic', Noise(tension_n=0.03, tracker_m=0.001)),
    'fast, 100 Hz tracker': (3, 'fast', Noise(tension_n=0.04, tracker_rate_hz=100.0)),
}


@functools.lru_cache(maxsize=None)
def effect_run(name):
    """Discover on a recording with ``name`` switched on (discover is not told)."""
    value, kind, noise = CASES[name]
    truth = EFFECTS[name].apply(PAPER, value)
    recording = simulate(truth, *profile(kind), noise=noise, seed=11,
                         description=f'SYNTHETIC test: {name}={value}')
    return report_dict(discover(recording, PAPER))


@functools.lru_cache(maxsize=None)
def clean_run(case):
    """Discover on a recording of the paper's arm with no effect."""
    seed, kind, noise = CLEAN[case]
    return report_dict(discover(simulate(PAPER, *profile(kind), noise=noise, seed=seed),
                                PAPER))


def test_every_catalog_effect_has_a_case():
    """Adding an effect to the catalog needs a detection case here."""
    # The multi-parameter tracker_registration has its own: test/test_controller_data.py.
    assert set(CASES) | {'tracker_registration'} == set(EFFECTS)


@pytest.mark.parametrize('name', sorted(CASES))
def test_undeclared_effect_is_found_and_recovered(name):
    """
    The undeclared effect is claimed alone and recovered.

    Its value lies in its 95 % interval, and the held-out error after is at the noise floor.
    """
    report = effect_run(name)
    value = CASES[name][0]
    assert [e['name'] for e in report['selected_effects']] == [name]
    effect = report['selected_effects'][0]
    part, = EFFECTS[name].components      # a planar arm's one parameter
    lo, hi = effect['ci95'][part.parameter]
    assert lo <= value <= hi, (effect['parameters'], (lo, hi))
    # The interval is informative: narrower than a tenth of the plausible range.
    assert hi - lo < 0.1 * np.ptp(part.bounds)
    floor = report['noise_floor_m']
    assert report['after']['heldout_rmse_m'] <= 1.08 * floor
    assert report['baseline']['heldout_rmse_m'] > report['after']['heldout_rmse_m'] + 1e-4
    assert report['explained'] is True
    assert report['synthetic'] is True


@pytest.mark.parametrize('case', sorted(CLEAN))
def test_clean_recordings_claim_nothing(case):
    """No effect is claimed on clean data, though the measured tensions are noisy."""
    report = clean_run(case)
    assert report['selected_effects'] == []
    assert report['explained'] is True
    floor = report['noise_floor_m']
    # The noise floor is estimated from the data: tracker noise on three axes plus what is
    # left of the prediction noise from tension noise once the tensions are denoised.
    sigma = CLEAN[case][2].tracker_m
    assert 0.93 * math.sqrt(3) * sigma < floor < 1.2 * math.sqrt(3) * sigma
    assert report['after']['heldout_rmse_m'] == report['baseline']['heldout_rmse_m']
    for candidate in report['candidates']:
        assert not candidate['claimable'], candidate


def test_creep_outside_the_catalog_is_not_explained():
    """Viscoelastic creep (the tip keeps moving in holds) is not claimed as explained."""
    recording = simulate(PAPER, *profile('single'), noise=Noise(), seed=5,
                         tip_disturbance=creep(PAPER, fraction=0.06, tau_s=2.0))
    report = report_dict(discover(recording, PAPER))
    assert report['explained'] is False
    assert report['verdict']['where']
    # Whatever it claims, the remaining held-out error stays well above the noise floor.
    assert report['after']['heldout_rmse_m'] > 1.1 * report['noise_floor_m']


def test_out_of_plane_deflection_is_not_explained():
    """A deflection out of the bending plane shows in the out-of-plane diagnostic."""
    recording = out_of_plane(simulate(PAPER, *profile('single'), noise=Noise(), seed=6), 0.05)
    report = report_dict(discover(recording, PAPER))
    assert report['explained'] is False
    assert 'out_of_plane' in report['verdict']['where']
    assert report['diagnostics']['after']['out_of_plane']['amplitude_m'] > 1e-3
    assert report['selected_effects'] == []


def test_friction_is_preferred_over_a_lag_that_mimics_its_hysteresis():
    """
    Friction beats the lag that mimics its hysteresis.

    The loading/unloading gap also looks like a lag; the held-out score decides and the
    hysteresis diagnostic names the signature.
    """
    report = effect_run('tendon_friction')
    base = report['diagnostics']['baseline']
    assert base['hysteresis']['structure'] is True
    assert report['diagnostics']['after']['hysteresis']['structure'] is False
    scores = {c['name']: c['heldout_rmse_m'] for c in report['candidates']}
    assert min(scores, key=scores.get) == 'tendon_friction'


def test_time_offset_shows_as_a_lag_on_ramps():
    """The rate diagnostic estimates the clock offset from the residual before any fit."""
    report = effect_run('time_offset')
    rate = report['diagnostics']['baseline']['rate']
    assert rate['structure'] is True
    assert rate['lag_s'] == pytest.approx(CASES['time_offset'][0], abs=0.02)


def test_table1_measured_points():
    """Eight static points: leave-one-out, clocks unidentifiable, no noise floor."""
    recording, _ = read_recording(TABLE1)
    report = report_dict(discover(recording, PAPER))
    assert report['synthetic'] is False
    assert report['folds'] == 8
    assert report['noise_floor_m'] is None and report['explained'] is False
    candidates = {c['name']: c for c in report['candidates']}
    assert set(candidates) == set(EFFECTS)
    assert candidates['time_offset']['identifiable'] is False
    assert not report['diagnostics']['baseline']['hysteresis']['testable']
    # The paper's model misses the measured tips by about 5 mm RMS (MODEL.md: mean 4.4,
    # max 9.1 mm).
    assert 4e-3 < report['baseline']['rmse_m'] < 6e-3
    assert report['baseline']['max_m'] == pytest.approx(9.1e-3, abs=0.1e-3)
    # An assumed tracker noise gives a floor (z is not measured, so two axes count).
    assumed = report_dict(discover(recording, PAPER, tracker_noise=1e-3))
    assert assumed['noise_floor_m'] == pytest.approx(math.sqrt(2) * 1e-3)
    assert assumed['noise']['method'] == 'assumed'


def test_noise_floor_from_holds_recovers_sigma():
    """
    Within-hold scatter about a line gives the per-axis sigma of a noise residual.

    It does so even when the residual drifts inside the holds.
    """
    rng = np.random.default_rng(0)
    stamps = np.arange(0.0, 40.0, 0.02)
    hold = np.where((stamps % 4.0) < 3.0, (stamps // 4.0).astype(int), -1)
    index = [np.flatnonzero(hold == h) for h in range(10)]
    sigma = np.array([0.5e-3, 1e-3, 0.7e-3])
    resid = rng.normal(0.0, 1.0, (stamps.size, 3)) * sigma + 1e-3 * stamps[:, None] / 40.0
    samples = residuals.describe_samples(stamps, np.ones((stamps.size, 2)),
                                         np.ones((stamps.size, 2)), np.zeros(stamps.size),
                                         np.zeros((stamps.size, 3)), index)
    noise = residuals.noise_floor(resid, samples)
    assert noise['method'] == 'within-hold scatter'
    np.testing.assert_allclose(noise['sigma_m'], sigma, rtol=0.06)
    assert noise['floor_m'] == pytest.approx(np.linalg.norm(sigma), rel=0.05)


def test_denoised_tensions_keep_ramps_and_remove_the_clipping_bias():
    """Ramps stay exact; holds lose most noise; a slack tendon's clipped mean shrinks."""
    stamps, truth = hold_profile([0.0, 5.0, 5.0, 2.0], hold_s=2.0, ramp_s=1.0, rate_hz=100.0)
    rng = np.random.default_rng(1)
    measured = truth + rng.normal(0.0, 0.04, truth.shape)
    denoised, info = denoised_tensions(stamps, measured)
    clean, _ = denoised_tensions(stamps, truth)
    # Away from the corners a linear ramp is unchanged by a centred mean.
    ramp = (stamps > 2.2) & (stamps < 2.8)
    np.testing.assert_allclose(clean[ramp, 0], truth[ramp, 0], atol=1e-12)
    hold = (stamps > 3.5) & (stamps < 7.5)
    assert np.std(denoised[hold, 0] - truth[hold, 0]) < 0.3 * 0.04
    clipped_raw = np.mean(np.maximum(measured[:, 1], 0.0))
    clipped = np.mean(np.maximum(denoised[:, 1], 0.0))
    assert clipped_raw == pytest.approx(0.04 / math.sqrt(2 * math.pi), rel=0.1)
    assert clipped < 0.3 * clipped_raw
    assert info['steady_fraction'][1] > 0.9


def test_rate_and_hysteresis_diagnostics_on_known_residuals():
    """A residual -lag * velocity gives the lag; a loading/unloading split gives the gap."""
    recording = simulate(PAPER, *profile('single'), noise=Noise(tracker_m=0.0), seed=2)
    report = report_dict(discover(recording, PAPER, max_effects=0))
    assert report['selected_effects'] == []
    prediction = predict(PAPER, recording)
    stamps = recording.tracker_stamps
    index = np.arange(stamps.size)
    holds = [index[(stamps > 2.0 + 3.0 * k + 0.2) & (stamps < 4.0 + 3.0 * k - 0.2)]
             for k in range(11)]
    samples = residuals.describe_samples(stamps, prediction.tensions, prediction.directions,
                                         prediction.phi, prediction.sensor, holds)
    noise = {'sigma_m': [1e-4, 1e-4, 1e-4], 'floor_m': math.sqrt(3) * 1e-4}
    lagged = np.zeros((stamps.size, 3))
    lagged[:, :2] = -0.05 * samples.velocity
    rate = residuals.diagnose(lagged, samples, noise)['rate']
    assert rate['lag_s'] == pytest.approx(0.05, rel=1e-6)
    gap = np.zeros((stamps.size, 3))
    gap[:, 1] = np.where(samples.loading, -0.5e-3, 0.5e-3)
    hysteresis = residuals.diagnose(gap, samples, noise)['hysteresis']
    assert hysteresis['testable'] is True
    assert hysteresis['gap_m'][1] == pytest.approx(1e-3, rel=1e-6)
    assert hysteresis['structure'] is True


def test_bad_arguments_raise_clear_errors():
    """Bad options name the problem."""
    recording = simulate(PAPER, *profile('single'), seed=1)
    with pytest.raises(ValueError, match='folds'):
        discover(recording, PAPER, folds=1)
    with pytest.raises(ValueError, match='unknown effects'):
        discover(recording, PAPER, effects=['gravity_wave'])
    few = recording.subset(np.arange(recording.tracker_stamps.size) < 2)
    with pytest.raises(ValueError, match='at least 3'):
        discover(few, PAPER)


def test_cli_end_to_end(tmp_path, capsys):
    """Go simulate, bag, softarm discover: report.json, report.md, params, plots."""
    value = 0.1
    truth = PAPER.replace(mu=value)
    recording = simulate(truth, *profile('single'), noise=Noise(), seed=21,
                         description='SYNTHETIC test: tendon_friction=0.1')
    bag = str(tmp_path / 'friction_bag')
    write_recording(recording, bag)
    out = tmp_path / 'out'
    assert cli.main(['discover', bag, '--out', str(out)]) == 0
    assert 'tendon_friction' in capsys.readouterr().out
    report = json.loads((out / 'report.json').read_text())
    for key in ('baseline', 'selected_effects', 'after', 'noise_floor_m', 'explained',
                'candidates'):
        assert key in report
    assert set(report['baseline']) >= {'rmse_m', 'max_m', 'heldout_rmse_m'}
    assert set(report['after']) >= {'rmse_m', 'heldout_rmse_m'}
    assert report['synthetic'] is True
    assert [e['name'] for e in report['selected_effects']] == ['tendon_friction']
    for candidate in report['candidates']:
        assert {'name', 'parameters', 'heldout_rmse_m', 'score'} <= set(candidate)
    assert report['messages']['read'] == report['messages']['used'] + \
        sum(report['messages']['rejected'].values())
    # The updated params file is what the node and replay read: friction on, in the CI.
    updated = load_params(str(out / 'params_updated.yaml'))
    lo, hi = report['selected_effects'][0]['ci95']['mu']
    assert lo <= updated.mu <= hi and lo <= value <= hi
    before = np.linalg.norm(predict(PAPER, recording).sensor - recording.tip, axis=1)
    after = np.linalg.norm(predict(updated, recording).sensor - recording.tip, axis=1)
    assert np.sqrt(np.nanmean(after ** 2)) < 0.85 * np.sqrt(np.nanmean(before ** 2))
    markdown = (out / 'report.md').read_text()
    assert 'SYNTHETIC' in markdown and 'tendon_friction' in markdown
    for name in report['plots']:
        assert (out / name).stat().st_size > 10000
    # Fed back in, the updated params leave nothing to claim.
    again = tmp_path / 'again'
    assert cli.main(['discover', bag, '--params', str(out / 'params_updated.yaml'), '--out',
                     str(again), '--no-plots']) == 0
    report = json.loads((again / 'report.json').read_text())
    assert report['selected_effects'] == [] and report['explained'] is True
    assert report['plots'] == []


def test_cli_bad_input_is_an_error_message(tmp_path, capsys):
    """A missing bag or a bad option gives exit code 1 and a message, no traceback."""
    assert cli.main(['discover', str(tmp_path / 'missing'), '--out', str(tmp_path)]) == 1
    assert 'softarm discover: error' in capsys.readouterr().err
    assert cli.main(['discover', TABLE1, '--out', str(tmp_path / 'x'), '--folds', '1']) == 1
    assert 'folds' in capsys.readouterr().err
