"""softarm simulate on 3-D / N-tendon params, and calibrate/discover on its time series."""
import json
import os

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from softarm_model.analysis.simulate import simulate, staircase, sweep_levels
from softarm_model.bag import read_recording, write_recording
from softarm_model.cli import main
from softarm_model.model import load_params, solve, StiffnessLaw

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
I_SUPPORT = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
SOROMOX = os.path.join(ROOT, 'config', 'soromox.yaml')
NOISELESS = ('--tracker-noise', '0', '--tracker-angle-noise', '0', '--tension-noise', '0',
             '--jitter', '0')
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def _simulate(tmp_path, name, *args):
    out = str(tmp_path / name)
    assert main(['simulate', '--out', out, *args]) == 0
    return out


def _replay(tmp_path, bag, params):
    out = str(tmp_path / (os.path.basename(bag) + '_replay'))
    assert main(['replay', bag, '--params', params, '--out', out]) == 0
    with open(os.path.join(out, 'replay.json'), encoding='utf-8') as stream:
        return json.load(stream)


def _messages(bag, topic):
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        return [JAZZY.deserialize_cdr(raw, c.msgtype)
                for c, _, raw in reader.messages(connections=connections)]


@pytest.mark.parametrize('params', [I_SUPPORT, SOROMOX])
def test_noiseless_simulate_replays_to_the_model(tmp_path, params):
    """Replay with the same params reproduces the simulated tip and markers (< 1e-9 m)."""
    bag = _simulate(tmp_path, 'sim', '--params', params, '--duration', '20', '--high', '6',
                    *NOISELESS)
    report = _replay(tmp_path, bag, params)
    assert report['synthetic'] and report['samples'] > 900
    assert report['tip_error_m']['max'] < 1e-9
    for marker in report.get('markers_error_m') or ():
        assert marker['max'] < 1e-9
    assert report['orientation_error_deg']['max'] < 1e-6     # the full 3-D tip rotation


def test_replay_scores_the_3d_tip_orientation(tmp_path):
    """A tracker frame turned by r: every tip orientation is off by |r|, in any direction."""
    turn = np.array([0.02, -0.03, 0.05])
    bag = _simulate(tmp_path, 'turned', '--params', I_SUPPORT, '--duration', '10', '--high',
                    '6', *NOISELESS, '--effect',
                    'tracker_registration=' + ','.join(str(v) for v in
                                                       (turn[2], 0, 0, turn[0], turn[1], 0)))
    report = _replay(tmp_path, bag, I_SUPPORT)
    angle = np.degrees(np.linalg.norm(turn))
    orientation = report['orientation_error_deg']
    assert orientation['mean'] == pytest.approx(angle, abs=1e-6)
    assert orientation['max'] == pytest.approx(angle, abs=1e-6)
    # The measured SoRoMoX bag has no orientation (identity quaternions): none is scored.
    soromox = _replay(tmp_path, os.path.join(ROOT, 'bags', 'soromox'), SOROMOX)
    assert soromox['orientation_error_deg']['mean'] is None


def test_3d_bag_layout_quaternion_and_names(tmp_path):
    """N tension names in the file's order, the full tip quaternion, the params' markers."""
    bag = _simulate(tmp_path, 'sim', '--params', SOROMOX, '--profile', 'steps', '--levels',
                    '2,5', '--hold', '1', '--ramp', '0.5', '--tendon', 'tendon_2', *NOISELESS)
    params = load_params(SOROMOX)
    tensions = _messages(bag, '/softarm/tendon_tensions')
    assert all(list(m.name) == ['tendon_1', 'tendon_2'] for m in tensions)
    efforts = np.array([m.effort for m in tensions])
    assert np.max(efforts[:, 0]) == 0.0 and np.max(efforts[:, 1]) == pytest.approx(5.0)
    poses = _messages(bag, '/tracker/tip_pose')
    markers = _messages(bag, '/tracker/markers')
    assert len(markers) == len(poses) and all(len(m.poses) == 3 for m in markers)
    recording, _ = read_recording(bag, tendon_names=params.tendon_names)
    last = recording.tensions[-1]
    want = solve(params, last)
    q = poses[-1].pose.orientation
    # (w, x, y, z) of R(L), the section frame at the tip (eq. 14-15); out of the x-y plane.
    # (A cold single solve against the bag's warm-started batch: the solver tolerance.)
    np.testing.assert_allclose([q.w, q.x, q.y, q.z], want.quaternion[-1], atol=1e-8)
    assert abs(q.y) > 0.1 and abs(q.z) > 0.1       # not a turn about z alone
    p = poses[-1].pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], want.sensor, atol=1e-9)
    got = [[m.position.x, m.position.y, m.position.z] for m in markers[-1].poses]
    np.testing.assert_allclose(got, want.markers[:3], atol=1e-9)


def test_3d_tracker_noise_is_isotropic(tmp_path):
    """The tip carries sigma per axis in 3-D and the quaternion a rotation of sigma per axis."""
    params = load_params(I_SUPPORT)
    stamps, tensions = staircase([[0.0, 0.0, 0.0], [4.0, 1.0, 0.0], [1.0, 0.0, 5.0]], 20.0,
                                 1.0)
    clean = simulate(params, stamps, tensions, noise=_noise(0.0, 0.0))
    noisy = simulate(params, stamps, tensions, noise=_noise(0.001, 0.01))
    error = noisy.tip - clean.tip
    np.testing.assert_allclose(error.std(axis=0), 0.001, rtol=0.1)
    assert np.all(np.abs(error.mean(axis=0)) < 2e-4)
    # Angle of the relative rotation: a chi distribution with 3 dof of scale sigma.
    dot = np.abs(np.sum(noisy.tip_quaternion * clean.tip_quaternion, axis=1))
    angle = 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))
    assert np.sqrt(np.mean(angle ** 2)) == pytest.approx(np.sqrt(3) * 0.01, rel=0.1)


def _noise(tracker_m, tracker_rad):
    from softarm_model.analysis.simulate import Noise
    return Noise(tension_n=0.0, tracker_m=tracker_m, tracker_rad=tracker_rad, jitter_s=0.0)


def test_profiles_name_tendons(tmp_path):
    """--tendon picks the driven tendon, --tension holds others; antagonistic takes all N."""
    bag = _simulate(tmp_path, 'steps', '--params', I_SUPPORT, '--profile', 'steps',
                    '--levels', '1,3', '--hold', '1', '--ramp', '0.5', '--tendon', 'tendon_2',
                    '--tension', 'tendon_3=1.5', *NOISELESS)
    recording, _ = read_recording(bag, tendon_names=load_params(I_SUPPORT).tendon_names)
    t = recording.tensions
    assert np.all(t[:, 0] == 0.0) and np.allclose(t[:, 2], 1.5, atol=1e-12)
    assert t[0, 1] == pytest.approx(1.0) and t[-1, 1] == pytest.approx(3.0)
    assert 'tendon_2: holds at 1, 3 N, tendon_1 slack, tendon_3 at 1.5 N' in \
        recording.description
    bag = _simulate(tmp_path, 'ant', '--params', I_SUPPORT, '--profile', 'antagonistic',
                    '--steps', '3', '--hold', '0.5', '--ramp', '0.5', '--high', '4',
                    *NOISELESS)
    recording, _ = read_recording(bag, tendon_names=load_params(I_SUPPORT).tendon_names)
    t = recording.tensions
    # Each tendon in turn climbs to --high while the others rest at the pretension.
    peaks = [recording.tension_stamps[np.argmax(t[:, j])] for j in range(3)]
    assert peaks[0] < peaks[1] < peaks[2]
    assert np.all(np.sum(t > 1.0 + 1e-9, axis=1) <= 1)
    assert np.max(t) == pytest.approx(4.0)


def test_3d_bad_options(tmp_path, capsys):
    """Options that do not fit the file are refused in one line."""
    out = str(tmp_path / 'x')
    cases = (
        (['--params', I_SUPPORT, '--tendon', 'tendon_9'], 'not a tendon of the params file'),
        (['--params', I_SUPPORT, '--second', 'constant', '--t2', '2'], 'use --tension'),
        (['--params', I_SUPPORT, '--tension', 'tendon_1=2'], 'give another tendon'),
        (['--params', I_SUPPORT, '--effect', 'tracker_registration=0.1,0,0'],
         'takes 6 values for a 3-D arm (angle_rad, dx_m, dy_m, angle_x_rad, angle_y_rad, '
         'dz_m), got 3'),
        (['--params', SOROMOX, '--markers', '3'], 'drop --markers'),
        (['--params', I_SUPPORT, '--profile', 'controller', '--tendon', 'tendon_2'],
         'not controller'),
    )
    for args, message in cases:
        assert main(['simulate', '--out', out, '--duration', '5', *args]) == 1
        err = capsys.readouterr().err
        assert message in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1


def _sweep(truth, seed, steps=5):
    levels = sweep_levels(0.5, 10.0, steps)
    rows = np.zeros((levels.size, 3))
    rows[:, 0] = levels
    stamps, tensions = staircase(rows, 4.0, 1.5)
    return simulate(truth, stamps, tensions, seed=seed, start_time=1767225600.0,
                    description='SYNTHETIC test sweep')


def test_calibrate_recovers_3d_law_coefficients(tmp_path):
    """i_support_3t with non-default EI and AE laws: the time-series calibration recovers them."""
    params = load_params(I_SUPPORT)
    truth = params.replace(
        ei=StiffnessLaw((0.0018, 0.02), params.ei.calibrated_range),
        ae=StiffnessLaw(tuple(0.7 * c for c in params.ae.coefficients),
                        params.ae.calibrated_range))
    bag = write_recording(_sweep(truth, seed=1), str(tmp_path / 'sim'))
    out = str(tmp_path / 'cal' / 'params.yaml')
    assert main(['calibrate', bag, '--params', I_SUPPORT, '--out', out]) == 0
    with open(os.path.join(tmp_path, 'cal', 'calibration.json'), encoding='utf-8') as stream:
        report = json.load(stream)
    # Every sample of the staircase is fitted (holds and ramps), held out in time blocks.
    assert report['kind'] == 'time_series' and report['synthetic']
    assert report['holds'] == 9 and report['folds'] >= 5 and report['samples'] > 2000
    fitted = report['parameters']
    assert set(fitted) == {'ei_coef_1', 'ei_coef_0', 'ae_law_scale'}
    for name, want in (('ei_coef_1', 0.0018), ('ei_coef_0', 0.02), ('ae_law_scale', 0.7)):
        lo, hi = fitted[name]['ci95']
        assert lo < want < hi, (name, fitted[name])
        assert hi - lo < 0.1 * want
    written = load_params(out)
    np.testing.assert_allclose(written.ei.coefficients,
                               [fitted['ei_coef_1']['value'], fitted['ei_coef_0']['value']],
                               rtol=1e-9)
    np.testing.assert_allclose(written.ae.coefficients,
                               fitted['ae_law_scale']['value'] *
                               np.asarray(params.ae.coefficients), rtol=1e-9)
    # Held out, the tip error is the tracker noise (sqrt(3) 0.5 mm RMS), from ~3 mm before;
    # the data's own floor (high-frequency residual or holds) says the same.
    noise = np.sqrt(3) * 0.0005
    [heldout] = report['heldout_error_m']
    assert heldout['name'] == 'tip' and heldout['rms'] < 1.1 * noise
    assert heldout['rms'] < 1.1 * report['noise_floor_m']
    assert 0.9 * noise < report['noise_floor_m'] < 1.1 * noise
    assert report['start_error_m'][0]['mean'] > 2e-3
    # Replayed with the written file and the tensions as recorded: still about the noise.
    assert report['replay_error_m'][0]['rms'] < 1.2 * noise


def test_discover_names_a_3d_sensor_offset_and_claims_nothing_without(tmp_path):
    """A 10 mm sensor offset is named held-out (and estimated); noise alone claims none."""
    found = _simulate(tmp_path, 'offset', '--params', I_SUPPORT, '--steps', '4', '--hold',
                      '4', '--ramp', '1.5', '--effect', 'sensor_offset=0.01', '--seed', '4')
    clean = _simulate(tmp_path, 'clean', '--params', I_SUPPORT, '--steps', '4', '--hold',
                      '4', '--ramp', '1.5', '--seed', '5')
    reports = {}
    for bag in (found, clean):
        out = bag + '_discover'
        assert main(['discover', bag, '--params', I_SUPPORT, '--out', out, '--no-plots']) == 0
        with open(os.path.join(out, 'report.json'), encoding='utf-8') as stream:
            reports[bag] = json.load(stream)
    report = reports[found]
    [chosen] = report['selected_effects']
    assert chosen['name'] == 'sensor_offset' and 'tendon' not in chosen
    value = chosen['parameters']['offset_m']
    assert value == pytest.approx(0.01, abs=2e-4)
    floor = report['noise_floor_m']
    assert report['baseline']['heldout_rmse_m'] > 5e-3
    assert report['after']['heldout_rmse_m'] <= 1.1 * floor
    assert report['explained']
    assert os.path.exists(os.path.join(found + '_discover', 'params_updated.yaml'))
    assert load_params(report['params_updated']).sensor_offset == pytest.approx(value, abs=0)
    honest = reports[clean]
    assert honest['selected_effects'] == [] and honest['explained']
    assert honest['after'] == honest['baseline']
    assert honest['baseline']['heldout_rmse_m'] <= 1.1 * honest['noise_floor_m']
    assert not any(c['claimable'] for c in honest['candidates'])
    # The catalog was tried, not skipped: every effect, per-tendon ones once per tendon.
    tried = {(c['name'], c.get('tendon')) for c in honest['candidates']}
    assert len(tried) == len(honest['candidates']) >= 14
    assert {('tendon_bias', f'tendon_{j}') for j in (1, 2, 3)} <= tried
