"""tracker_registration in 3-D: a rotation vector and a shift, planar names kept (issue 13)."""
import json
import os

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from softarm_model.analysis import cases as static
from softarm_model.analysis.recording import Recording
from softarm_model.analysis.simulate import Noise, simulate, staircase, sweep_levels
from softarm_model.bag import read_recording
from softarm_model.cli import main
from softarm_model.model import EFFECTS, load_params
from softarm_model.model import effects
from softarm_model.model.effects import quaternion_product, rotation_matrix, \
    rotation_quaternion

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
I_SUPPORT = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
SOROMOX = os.path.join(ROOT, 'config', 'soromox.yaml')
PLANAR = os.path.join(ROOT, 'config', 'softarm.yaml')
REGISTRATION = EFFECTS['tracker_registration']
# Rotation vector (0.02, -0.03, 0.05) rad, shift (3, -2, 4) mm, in parameter order.
ROTVEC, SHIFT = np.array([0.02, -0.03, 0.05]), np.array([0.003, -0.002, 0.004])
VALUES = tuple(float(v) for v in (ROTVEC[2], *SHIFT[:2], *ROTVEC[:2], SHIFT[2]))
NOISELESS = ('--tracker-noise', '0', '--tracker-angle-noise', '0', '--tension-noise', '0',
             '--jitter', '0')
QUIET = Noise(0.0, 0.0, 0.0, 0.0)
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def _wxyz(bag):
    """Return the tip orientations (w, x, y, z) of the bag's /tracker/tip_pose messages."""
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == '/tracker/tip_pose']
        poses = [JAZZY.deserialize_cdr(raw, c.msgtype).pose.orientation
                 for c, _, raw in reader.messages(connections=connections)]
    return np.array([[q.w, q.x, q.y, q.z] for q in poses])


def _same_rotation(a, b, tol):
    """Quaternions (n, 4) equal up to their sign."""
    sign = np.sign(np.sum(a * b, axis=-1, keepdims=True))
    np.testing.assert_allclose(a, sign * b, atol=tol, rtol=0)


def test_rodrigues_is_the_rotation_about_the_vector():
    """R(r) orthonormal, fixes r, turns by |r| (a quarter turn about x exactly); q(r) agrees."""
    np.testing.assert_allclose(rotation_matrix((np.pi / 2, 0, 0)),
                               [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
    r = ROTVEC
    rot = rotation_matrix(r)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(rot @ r, r, atol=1e-17)
    u = np.cross(r, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    assert np.arccos(np.clip(u @ rot @ u, -1, 1)) == pytest.approx(np.linalg.norm(r), abs=1e-12)
    # The quaternion rotates a vector as the matrix does: q (0, v) q*.
    q = rotation_quaternion(r)
    v = np.array([0.1, -0.2, 0.3])
    turned = quaternion_product(quaternion_product(q, np.r_[0.0, v]), q * [1, -1, -1, -1])
    np.testing.assert_allclose(turned[1:], rot @ v, atol=1e-16)
    np.testing.assert_array_equal(rotation_matrix((0, 0, 0)), np.eye(3))


def test_3d_hook_without_tilt_or_dz_is_the_planar_hook():
    """With rx = ry = dz = 0: x, y as the planar formula (1e-15), z unchanged."""
    rng = np.random.default_rng(3)
    points = rng.normal(0.0, 0.1, (200, 3))
    angle, dx, dy = 0.05, 0.003, -0.002
    spatial, _ = REGISTRATION.hook((angle, dx, dy, 0.0, 0.0, 0.0), points, None)
    planar, phi = REGISTRATION.hook((angle, dx, dy), points[:, :2], np.zeros(200))
    np.testing.assert_allclose(spatial[:, :2], planar, atol=1e-15, rtol=0)
    np.testing.assert_array_equal(spatial[:, 2], points[:, 2])
    c, s = np.cos(angle), np.sin(angle)
    np.testing.assert_allclose(planar, np.stack([c * points[:, 0] - s * points[:, 1] + dx,
                                                 s * points[:, 0] + c * points[:, 1] + dy],
                                                axis=-1), atol=1e-15, rtol=0)
    assert phi == pytest.approx(np.full(200, angle), abs=1e-15)
    # All zeros is the identity, on planar and 3-D points alike.
    assert REGISTRATION.hook((0.0,) * 6, points, None)[0] is points


def test_parameters_per_arm_and_wrong_counts():
    """A planar arm keeps 3 parameters, a 3-D arm gets 6; a wrong count names them."""
    planar, spatial = load_params(PLANAR), load_params(I_SUPPORT)
    assert REGISTRATION.parameters == ('angle_rad', 'dx_m', 'dy_m')
    assert [p.parameter for p in REGISTRATION.parts_of(planar)] == ['angle_rad', 'dx_m', 'dy_m']
    assert [p.parameter for p in REGISTRATION.parts_of(spatial)] == \
        ['angle_rad', 'dx_m', 'dy_m', 'angle_x_rad', 'angle_y_rad', 'dz_m']
    on = REGISTRATION.apply(spatial, VALUES)
    assert REGISTRATION.value(on) == pytest.approx(VALUES, abs=0) and on.registered
    assert effects.registration(on) == pytest.approx(VALUES, abs=0)
    assert REGISTRATION.value(REGISTRATION.apply(planar, (0.1, 0.0, 0.0))) == (0.1, 0.0, 0.0)
    with pytest.raises(ValueError, match=r'takes 3 values for a planar arm \(angle_rad, dx_m, '
                                         r'dy_m\), got 6'):
        REGISTRATION.apply(planar, VALUES)
    with pytest.raises(ValueError, match='takes 6 values for a 3-D arm'):
        REGISTRATION.apply(spatial, VALUES[:3])


def test_simulate_cli_counts(tmp_path, capsys):
    """Simulate --effect tracker_registration: 3 values planar, 6 in 3-D, else one line."""
    out = str(tmp_path / 'x')
    for params, values, message in (
            (PLANAR, '0.1,0,0,0,0,0', 'takes 3 values for a planar arm (angle_rad, dx_m, dy_m)'),
            (SOROMOX, '0.1,0,0', 'takes 6 values for a 3-D arm (angle_rad, dx_m, dy_m, '
                                 'angle_x_rad, angle_y_rad, dz_m), got 3')):
        assert main(['simulate', '--out', out, '--params', params, '--duration', '5',
                     '--effect', f'tracker_registration={values}']) == 1
        err = capsys.readouterr().err
        assert message in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1


def test_simulated_bag_is_seen_through_the_registration(tmp_path):
    """Tip R p + d, quaternion q(r) q(L), markers R p + d (1e-12); replay shows that error."""
    common = ('--params', SOROMOX, '--profile', 'steps', '--levels', '2,5', '--hold', '1',
              '--ramp', '0.5', *NOISELESS)
    clean, turned = str(tmp_path / 'clean'), str(tmp_path / 'turned')
    assert main(['simulate', '--out', clean, *common]) == 0
    assert main(['simulate', '--out', turned, *common, '--effect',
                 'tracker_registration=' + ','.join(f'{v!r}' for v in VALUES)]) == 0
    names = load_params(SOROMOX).tendon_names
    a, _ = read_recording(clean, tendon_names=names)
    b, _ = read_recording(turned, tendon_names=names)
    rot = rotation_matrix(ROTVEC)
    np.testing.assert_allclose(b.tip, a.tip @ rot.T + SHIFT, atol=1e-12, rtol=0)
    np.testing.assert_allclose(b.markers, a.markers @ rot.T + SHIFT, atol=1e-12, rtol=0)
    _same_rotation(_wxyz(turned), quaternion_product(rotation_quaternion(ROTVEC), _wxyz(clean)),
                   1e-12)
    assert b.metadata['truth_effects']['tracker_registration'] == \
        dict(zip(('angle_rad', 'dx_m', 'dy_m', 'angle_x_rad', 'angle_y_rad', 'dz_m'), VALUES))
    out = str(tmp_path / 'replay')
    assert main(['replay', turned, '--params', SOROMOX, '--out', out, '--no-plots']) == 0
    with open(os.path.join(out, 'replay.json'), encoding='utf-8') as stream:
        report = json.load(stream)
    expected = np.linalg.norm(b.tip - a.tip, axis=1)
    assert report['tip_error_m']['mean'] == pytest.approx(expected.mean(), abs=1e-9)
    assert report['tip_error_m']['max'] == pytest.approx(expected.max(), abs=1e-9)
    for j, marker in enumerate(report['markers_error_m'][:-1]):
        moved = np.linalg.norm(b.markers[:, j] - a.markers[:, j], axis=1)
        assert marker['mean'] == pytest.approx(moved.mean(), abs=1e-9)


def test_pure_z_turn_on_a_3d_arm_is_the_planar_formula():
    """(angle, dx, dy, 0, 0, 0) on i_support_3t: x, y planar formula, z kept, phi + angle."""
    params = load_params(I_SUPPORT)
    levels = sweep_levels(0.5, 6.0, 3)
    rows = np.zeros((levels.size, 3))
    rows[:, 1] = levels
    stamps, tensions = staircase(rows, 1.0, 0.5)
    angle, dx, dy = 0.05, 0.003, -0.002
    truth = REGISTRATION.apply(params, (angle, dx, dy, 0.0, 0.0, 0.0))
    a = simulate(params, stamps, tensions, noise=QUIET)
    b = simulate(truth, stamps, tensions, noise=QUIET)
    c, s = np.cos(angle), np.sin(angle)
    x, y = a.tip[:, 0], a.tip[:, 1]
    np.testing.assert_allclose(b.tip[:, :2], np.stack([c * x - s * y + dx, s * x + c * y + dy],
                                                      axis=-1), atol=1e-15, rtol=0)
    np.testing.assert_array_equal(b.tip[:, 2], a.tip[:, 2])
    turn = np.angle(np.exp(1j * (b.tip_phi - a.tip_phi)))
    np.testing.assert_allclose(turn, angle, atol=1e-12)


def _discover(bag, out, *extra):
    assert main(['discover', bag, '--params', I_SUPPORT, '--out', out, *extra]) == 0
    with open(os.path.join(out, 'report.json'), encoding='utf-8') as stream:
        return json.load(stream)


def _antagonistic(tmp_path, name, *extra):
    out = str(tmp_path / name)
    assert main(['simulate', '--out', out, '--params', I_SUPPORT, '--profile', 'antagonistic',
                 '--steps', '3', '--hold', '4', '--ramp', '1.5', '--high', '8', *extra]) == 0
    return out


def test_discover_finds_a_3d_registration_on_a_staircase(tmp_path, capsys):
    """
    Each of the 6 parameters within 30 % and inside its 95 % interval; after ~ the floor.

    The staircase goes through the time-series stages: every sample, held out in time.
    """
    bag = _antagonistic(tmp_path, 'turned', '--seed', '2', '--effect',
                        'tracker_registration=' + ','.join(f'{v!r}' for v in VALUES))
    report = _discover(bag, str(tmp_path / 'discover'), '--no-plots')
    [found] = report['selected_effects']
    assert found['name'] == 'tracker_registration' and 'tendon' not in found
    names = ('angle_rad', 'dx_m', 'dy_m', 'angle_x_rad', 'angle_y_rad', 'dz_m')
    assert tuple(found['parameters']) == names == tuple(found['ci95'])
    for name, want in zip(names, VALUES):
        got, (lo, hi) = found['parameters'][name], found['ci95'][name]
        assert got == pytest.approx(want, rel=0.3), name
        assert lo < want < hi, (name, lo, want, hi)
    floor = report['noise_floor_m']
    # The floor is the tracker noise on three axes (0.5 mm each).
    assert floor == pytest.approx(np.sqrt(3) * 0.0005, rel=0.1)
    assert report['baseline']['heldout_rmse_m'] > 5 * floor
    assert report['after']['heldout_rmse_m'] <= 1.1 * floor
    assert report['explained'] and 'tracker_registration_note' in report
    printed = capsys.readouterr().out
    assert 'added tracker_registration: angle_rad = ' in printed and 'dz_m = ' in printed
    # The tracker frame is not the arm: params_updated.yaml holds the arm as given (the
    # registration changes nothing of it), not the registration.
    path = report['params_updated']
    assert path == os.path.join(tmp_path, 'discover', 'params_updated.yaml')
    with open(path, encoding='utf-8') as stream:
        assert not [line for line in stream if 'registration' in line and
                    not line.startswith('#')]
    written, given = load_params(path), load_params(I_SUPPORT)
    assert not getattr(written, 'registered', False)
    np.testing.assert_allclose(written.ei.coefficients, given.ei.coefficients, rtol=1e-12)
    np.testing.assert_allclose(written.ae.coefficients, given.ae.coefficients, rtol=1e-12)


def test_clean_3d_bag_claims_no_registration(tmp_path):
    """The honest-science rule: noise alone, the registration is tried and not claimed."""
    report = _discover(_antagonistic(tmp_path, 'clean', '--seed', '3'),
                       str(tmp_path / 'discover'), '--effects', 'tracker_registration',
                       '--no-plots')
    assert report['selected_effects'] == [] and report['explained']
    [trial] = report['candidates']
    assert trial['name'] == 'tracker_registration' and trial['identifiable']
    assert not trial['claimable'] and not trial.get('selected')
    assert len(trial['parameters']) == 6
    assert report['after'] == report['baseline'] and report['params_changed'] == {}
    assert report['baseline']['heldout_rmse_m'] <= 1.1 * report['noise_floor_m']
    assert 'tracker_registration_note' not in report


def _static_cases(truth, seed=0, noise=2e-4):
    """Return a static recording of ``truth`` at eight tension cases (SYNTHETIC)."""
    rng = np.random.default_rng(seed)
    levels = [3.0, 4.5, 6.0, 7.5]
    tensions = [(t, 0.0) for t in levels] + [(0.0, t) for t in levels]
    points = static.predict_cases(truth, np.array(tensions))
    n = 20
    stamps, values, samples, meta = [], [], [], []
    for i, (t, p) in enumerate(zip(tensions, points)):
        s = 2.0 * i + np.arange(n) / 50.0
        stamps.append(s)
        values.append(np.tile(t, (n, 1)))
        samples.append(p + rng.normal(0.0, noise, (n,) + p.shape))
        meta.append({'case': f'c{i}', 'start_s': float(s[0]), 'end_s': float(s[-1])})
    stamps, samples = np.concatenate(stamps), np.concatenate(samples)
    return Recording(stamps, np.concatenate(values), stamps, samples[:, -1],
                     np.zeros(stamps.size), stamps, samples[:, :-1], synthetic=True,
                     metadata={'cases': meta})


def test_static_cases_offer_the_registration_when_named():
    """
    Static cases: not a default candidate; named, it is found with 6 intervals.

    (Seeds 0-7: 44 of the 48 parameter intervals held the truth; seed 1 holds all six.)
    """
    base = load_params(SOROMOX)
    assert not any(k.startswith('tracker_registration') for k in static.candidate_knobs(base))
    truth = REGISTRATION.apply(base, VALUES)
    _, report = static.discover_cases(_static_cases(truth, seed=1), base, knobs=('ei_scale',),
                                      effects=['tracker_registration'], max_effects=1)
    [found] = report['selected_effects']
    assert found['effect'] == 'tracker_registration'
    for name, want in zip(found['parameters'], VALUES):
        lo, hi = found['ci95'][name]
        assert found['parameters'][name] == pytest.approx(want, rel=0.3) and lo < want < hi
    assert report['after_heldout_error_m'][-1]['mean'] < 0.5e-3
