"""Controller data (issue 13): two active tendons, smooth trajectories, tracker faults."""
import functools
import json

import numpy as np
import pytest

from softarm_model.analysis import residuals as res, robust
from softarm_model.analysis.discover import discover
from softarm_model.analysis.simulate import add_faults, antagonistic_profile, \
    controller_profile, creep, Faults, Noise, simulate
from softarm_model.bag import read_recording, write_recording
from softarm_model.cli import main
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams
from softarm_model.model.directions import infer_directions


def _simulate(tmp_path, name, *args):
    out = str(tmp_path / name)
    assert main(['simulate', '--out', out, *args]) == 0
    return out


def test_profiles_bend_both_ways_with_both_tendons_active(tmp_path):
    """Antagonistic staircases and controller trajectories: pretension, both directions."""
    stamps, tensions = antagonistic_profile(high=6.0, pretension=1.5, steps=3)
    assert tensions.min() == pytest.approx(1.5)
    drive = tensions[:, 0] - tensions[:, 1]
    assert drive.max() == pytest.approx(4.5) and drive.min() == pytest.approx(-4.5)
    stamps, tensions = controller_profile(60.0, low=1.0, high=7.0, seed=4)
    assert tensions.min() == pytest.approx(1.0) and tensions.max() == pytest.approx(7.0)
    assert np.ptp(tensions[:, 0] - tensions[:, 1]) > 4.0
    # No holds: the fastest tendon moves on almost every 0.5 s stretch.
    speed = np.abs(np.gradient(tensions, stamps, axis=0)).max(axis=1)
    assert np.mean(speed < 0.05) < 0.05
    # Each tendon reverses its direction of motion every few seconds, on its own.
    dirs = infer_directions(tensions, 0.3)
    flips = np.count_nonzero(np.diff(dirs, axis=0), axis=0)
    assert np.all(flips >= 60.0 / 8.0) and np.all(flips <= 60.0 / 1.0)
    assert np.mean(dirs[:, 0] != dirs[:, 1]) > 0.2
    # The CLI writes it, labelled SYNTHETIC, at the rates asked.
    bag = _simulate(tmp_path, 'ctrl', '--profile', 'controller', '--duration', '20',
                    '--pretension', '0.8', '--high', '6', '--tracker-rate', '40')
    recording, account = read_recording(bag)
    assert recording.synthetic and 'SYNTHETIC' in recording.description
    assert recording.tensions.min() > 0.6 and account['rejected'] == {}
    assert np.median(np.diff(recording.tracker_stamps)) == pytest.approx(0.025, abs=1e-3)


def test_faults_are_what_was_asked():
    """Spikes of 5-30 mm on the asked fraction, dropouts of the asked length, duplicates."""
    stamps, tensions = controller_profile(80.0, seed=1)
    clean = simulate(ArmParams(), stamps, tensions, noise=Noise(tracker_m=0.0), seed=2)
    rec = add_faults(clean, Faults(outliers=0.02, dropout_s=3.0, duplicates=0.01), seed=2)
    info = rec.metadata['faults']
    assert len(info['dropouts']) == 2
    gaps = np.diff(rec.tracker_stamps)
    assert np.count_nonzero(gaps > 2.9) == 2 and gaps.max() < 3.1
    assert np.count_nonzero(gaps == 0) == info['duplicates']
    assert info['duplicates'] == pytest.approx(0.01 * rec.tracker_stamps.size, rel=0.4)
    # Every kept pose is the clean one or a spike of 5-30 mm.
    index = np.searchsorted(clean.tracker_stamps, rec.tracker_stamps)
    moved = np.linalg.norm(rec.tip - clean.tip[index], axis=1)
    spikes = moved[moved > 0]
    assert spikes.min() >= 0.005 and spikes.max() <= 0.03
    assert np.unique(rec.tracker_stamps[moved > 0]).size == \
        pytest.approx(0.02 * clean.tracker_stamps.size, rel=0.3)


PAPER = ArmParams()
# Not the simulator defaults: a noisier tracker at 40 Hz, noisier load cells at 120 Hz.
CONTROLLER_NOISE = Noise(tracker_m=0.0007, tracker_rate_hz=40.0, tension_n=0.04,
                         tension_rate_hz=120.0, jitter_s=0.001)
FAULTS = Faults(outliers=0.01, dropout_s=2.0, duplicates=0.01)


@functools.lru_cache(maxsize=None)
def controller_run(mu, faults):
    """Discover on a 60 s SYNTHETIC controller recording (two tendons, no holds)."""
    stamps, tensions = controller_profile(60.0, low=1.0, high=9.0, seed=6)
    rec = simulate(PAPER.replace(mu=mu), stamps, tensions, noise=CONTROLLER_NOISE, seed=6)
    if faults:
        rec = add_faults(rec, FAULTS, seed=6)
    return rec, report_dict(discover(rec, PAPER))


def test_friction_with_two_active_tendons_on_a_smooth_trajectory():
    """Friction mu = 0.1 on smooth two-tendon data without holds: found, within 10 %."""
    _, report = controller_run(0.1, False)
    assert report['holds'] == 0
    assert report['noise']['method'].startswith('high-frequency')
    assert [e['name'] for e in report['selected_effects']] == ['tendon_friction']
    mu = report['selected_effects'][0]['parameters']['mu']
    lo, hi = report['selected_effects'][0]['ci95']['mu']
    assert mu == pytest.approx(0.1, rel=0.10) and lo <= 0.1 <= hi
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    assert report['explained'] is True


def test_tracker_faults_are_rejected_and_do_not_change_the_result():
    """1 % spikes, a dropout and duplicates: rejected, the floor and mu as without them."""
    rec, faulty = controller_run(0.1, True)
    _, clean = controller_run(0.1, False)
    injected = rec.metadata['faults']
    faults = faulty['tracker_faults']
    assert faults['duplicates'] == pytest.approx(injected['duplicates'], abs=2)  # ends cut
    # Every spike big enough to tell from noise is caught; (almost) nothing else is.
    assert injected['outliers'] - 2 <= faults['outliers'] <= injected['outliers'] + 2
    assert len(faults['dropouts']) == 1 and faults['dropouts'][0]['length_s'] == \
        pytest.approx(2.0, abs=0.1)
    assert faulty['noise_floor_m'] == pytest.approx(clean['noise_floor_m'], rel=0.03)
    assert faulty['noise_floor_m'] == pytest.approx(np.sqrt(3) * 0.0007, rel=0.1)
    assert [e['name'] for e in faulty['selected_effects']] == ['tendon_friction']
    assert faulty['selected_effects'][0]['parameters']['mu'] == pytest.approx(0.1, rel=0.1)
    assert faulty['explained'] is True


def test_clean_controller_recording_with_faults_claims_nothing():
    """No effect in the arm, tracker faults in the data: nothing claimed, explained."""
    _, report = controller_run(0.0, True)
    assert report['selected_effects'] == [] and report['explained'] is True
    assert report['tracker_faults']['outliers'] > 0


def test_noise_floor_from_high_frequency_agrees_with_holds():
    """On a staircase both exist: the second-difference floor matches the within-hold one."""
    stamps, tensions = antagonistic_profile(high=7.0, pretension=1.0, steps=3)
    for seed, noise in ((1, Noise(tracker_m=0.0004, tracker_rate_hz=60.0)),
                        (2, Noise(tracker_m=0.0012, tracker_rate_hz=25.0, tension_n=0.05))):
        rec = simulate(PAPER.replace(mu=0.05), stamps, tensions, noise=noise, seed=seed)
        result = discover(rec, PAPER, max_effects=0)
        report = report_dict(result)
        assert report['noise']['method'] == 'within-hold scatter'
        residual = result.measured - result.baseline
        hf = res.high_frequency_noise(residual, result.samples)
        assert hf['floor_m'] == pytest.approx(report['noise_floor_m'], rel=0.06)
        assert hf['floor_m'] == pytest.approx(np.sqrt(3) * noise.tracker_m, rel=0.08)


def test_robust_rule_errors():
    """Too few usable samples, too many outliers: clear errors; the account adds up."""
    stamps = np.arange(0.0, 4.0, 0.02)
    rng = np.random.default_rng(0)
    tip = rng.normal(0.0, 5e-4, (stamps.size, 3))
    tip[::4] += 0.02            # every fourth measured pose is a spike (the rule's input)
    residual = np.zeros(tip.shape)
    with pytest.raises(robust.TrackerFaultError, match=r'2[56] % of the tracker samples.*'
                                                       r'tracker frame'):
        robust.screen(stamps, tip, np.zeros(stamps.size), residual)
    with pytest.raises(robust.TrackerFaultError, match='only 40 usable tracker samples'):
        robust.screen(stamps[:40], tip[:40] * 0, np.zeros(40), residual[:40])
    # Sparse static trials (one pose per point, Table I) are not screened.
    sparse = robust.screen(np.arange(8.0) * 10, tip[:8], np.zeros(8), residual[:8])
    assert not sparse.screened and not sparse.outlier.any()
    account = {'read': 10, 'used': 8, 'rejected': {'unstamped': 2},
               'topics': {'/t': {'read': 10, 'used': 8, 'rejected': {'unstamped': 2}}}}
    out = robust.add_to_account(account, '/t', {'outlier': 3, 'duplicate': 1})
    for part in (out, out['topics']['/t']):
        assert part['used'] == 4 and part['used'] + sum(part['rejected'].values()) == 10


def _account_adds_up(account):
    for part in [account] + list(account['topics'].values()):
        assert part['used'] + sum(part['rejected'].values()) == part['read']


def test_cli_end_to_end_with_faults(tmp_path, capsys):
    """Simulate, discover and replay: outliers in the account, which adds up."""
    bag = _simulate(tmp_path, 'faulty', '--profile', 'controller', '--duration', '40',
                    '--effect', 'tendon_friction=0.1', '--outliers', '0.02', '--dropout', '2',
                    '--duplicates', '0.01', '--tracker-noise', '0.0006', '--seed', '2')
    out = tmp_path / 'disc'
    assert main(['discover', bag, '--out', str(out), '--no-plots', '--write-unexplained']) == 0
    text = capsys.readouterr().out
    assert 'SYNTHETIC' in text and 'outlier' in text
    report = json.loads((out / 'report.json').read_text())
    messages = report['messages']
    _account_adds_up(messages)
    tracker = messages['topics']['/tracker/tip_pose']
    assert tracker['rejected']['outlier'] == report['tracker_faults']['outliers'] > 10
    assert tracker['rejected']['duplicate'] > 0      # the reader drops repeats
    assert [e['name'] for e in report['selected_effects']] == ['tendon_friction']
    assert report['selected_effects'][0]['parameters']['mu'] == pytest.approx(0.1, rel=0.1)
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    replay_out = tmp_path / 'replay'
    assert main(['replay', bag, '--params', str(out / 'params_updated.yaml'), '--out',
                 str(replay_out), '--no-plots']) == 0
    replayed = json.loads((replay_out / 'replay.json').read_text())
    _account_adds_up(replayed['messages'])
    assert replayed['messages']['rejected']['outlier'] == \
        pytest.approx(report['tracker_faults']['outliers'], abs=3)
    # Spikes excluded: the replay error is the noise (and the node's direction lag), not 2 mm.
    assert replayed['tip_error_m']['rms'] < 1.6e-3


def test_cli_too_many_outliers_is_a_clear_error(tmp_path, capsys):
    """A third of the samples spiked: one line naming the fraction and the tracker frame."""
    bag = _simulate(tmp_path, 'bad', '--profile', 'controller', '--duration', '20',
                    '--outliers', '0.3')
    capsys.readouterr()
    assert main(['discover', bag, '--out', str(tmp_path / 'd'), '--no-plots']) == 1
    err = capsys.readouterr().err
    assert '% of the tracker samples are outliers' in err and 'tracker frame' in err
    assert 'Traceback' not in err


def test_tracker_registration_is_found_with_an_interval_per_parameter(tmp_path, capsys):
    """A tracker frame turned 3 deg and shifted by mm: tracker_registration, not a tilt."""
    bag = _simulate(tmp_path, 'reg', '--profile', 'antagonistic', '--duration', '40',
                    '--steps', '4', '--high', '7',
                    '--effect', 'tracker_registration=0.05,0.003,-0.002',
                    '--tracker-noise', '0.0008', '--tracker-rate', '60', '--seed', '5')
    recording, _ = read_recording(bag)
    assert recording.metadata['truth_effects'] == {
        'tracker_registration': {'angle_rad': 0.05, 'dx_m': 0.003, 'dy_m': -0.002}}
    out = tmp_path / 'disc'
    assert main(['discover', bag, '--out', str(out), '--no-plots']) == 0
    assert 'added tracker_registration: angle_rad = ' in capsys.readouterr().out
    report = json.loads((out / 'report.json').read_text())
    effect, = report['selected_effects']
    assert effect['name'] == 'tracker_registration'
    assert set(effect['parameters']) == set(effect['ci95']) == {'angle_rad', 'dx_m', 'dy_m'}
    for name, true in (('angle_rad', 0.05), ('dx_m', 0.003), ('dy_m', -0.002)):
        lo, hi = effect['ci95'][name]
        assert effect['parameters'][name] == pytest.approx(true, rel=0.3)
        assert lo <= true <= hi
    assert effect['near_bound'] == [] and report['explained'] is True
    assert report['after']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    # Sensor-side: the arm's params file is written unchanged, with a note.
    assert (out / 'params_updated.yaml').exists() and 'tracker_registration_note' in report


def test_misattribution_guard_on_an_effect_outside_the_catalog(tmp_path, capsys):
    """Creep: not explained, the stand-in warning names the tests; no params file by default."""
    stamps, tensions = antagonistic_profile(high=8.0, pretension=1.0, steps=3)
    rec = simulate(PAPER, stamps, tensions, noise=Noise(tracker_m=0.0006), seed=3,
                   tip_disturbance=creep(PAPER, 0.06, 2.0))
    report = report_dict(discover(rec, PAPER))
    assert report['explained'] is False
    if report['selected_effects']:
        stand_in = report['verdict']['stand_in']
        assert 'standing in' in stand_in['note']
        assert set(stand_in['structure_tests_firing']) <= set(report['verdict']['where'])
        for name in stand_in['structure_tests_firing']:
            assert name in stand_in['note']
    # The bound guard: an estimate near a search bound is reported as such.
    fit = [c for c in report['candidates'] if c.get('near_bound')]
    for c in fit:
        assert c['near_bound'] and set(c['near_bound']) <= set(c['parameters'])
    bag = str(tmp_path / 'creep')
    write_recording(rec, bag)
    out = tmp_path / 'd'
    assert main(['discover', bag, '--out', str(out), '--no-plots']) == 0
    text = capsys.readouterr().out
    assert 'explained: false' in text and 'not written' in text
    assert not (out / 'params_updated.yaml').exists()
    assert main(['discover', bag, '--out', str(out), '--no-plots',
                 '--write-unexplained']) == 0
    assert (out / 'params_updated.yaml').exists()
