"""The online estimator (analysis/online.py), simulate --drift and replay --online."""
import json
import os

import numpy as np
import pytest
from softarm_model.analysis.drift import Drift, DRIFT_CHUNKS
from softarm_model.analysis.online import observe, OnlineEstimator, RELINEARISE_EVERY, \
    RELINEARISE_M, run_online, tip_covariance, track_recording
from softarm_model.analysis.recording import predict
from softarm_model.analysis.simulate import controller_profile, Noise, simulate
from softarm_model.cli import main
from softarm_model.model import ArmParams, EFFECTS, load_params
from softarm_model.model.scalars import select

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIGMA = 5e-4                        # tracker noise per axis [m] (simulate's default)
# The noise floor: the RMS 3-D distance a perfect model leaves, sqrt(3) sigma for isotropic
# per-axis noise sigma on x, y and z (simulate puts noise on all three).
FLOOR = np.sqrt(3.0) * SIGMA
SETTLE_S = 10.0


def _recording(duration=40.0, drift=(), seed=3, params=None):
    params = ArmParams() if params is None else params
    stamps, tensions = controller_profile(duration, 1.0, 10.0, seed=seed,
                                          tendons=len(params.tendon_names))
    return params, simulate(params, stamps, tensions, noise=Noise(tracker_m=SIGMA), seed=seed,
                            drift=drift)


def _scored(params, recording, names=('ei_scale',)):
    prediction = predict(params, recording)
    run = track_recording(OnlineEstimator(params, list(names), sigma_m=SIGMA), recording,
                          prediction)
    rows = np.flatnonzero(prediction.valid)
    after = run.stamps >= recording.start + SETTLE_S
    online = np.linalg.norm(run.residual[after], axis=1)
    open_loop = np.linalg.norm(recording.tip[rows] - prediction.sensor[rows], axis=1)[after]
    return run, after, online, open_loop


def rms(values):
    """Return the root mean square."""
    return float(np.sqrt(np.mean(np.square(values))))


def test_linear_gaussian_toy_is_the_kalman_filter():
    """The tracker shift (dx, dy) enters the tip linearly: the EKF is the Kalman filter."""
    params = ArmParams()
    names = ['tracker_registration.dx_m', 'tracker_registration.dy_m']
    prior_sigma, rate = 0.004, 0.001
    est = OnlineEstimator(params, names, sigma_m=SIGMA,
                          prior_sigma=dict.fromkeys(names, prior_sigma),
                          drift_rate=dict.fromkeys(names, rate), gate_probability=1 - 1e-12)
    rng = np.random.default_rng(7)
    truth = np.array([0.003, -0.002])
    x, P = np.zeros(2), np.eye(2) * prior_sigma ** 2
    H = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    R = np.eye(3) * SIGMA ** 2
    last = None
    for i in range(60):
        t = 0.02 * i
        tensions = rng.uniform(0.5, 8.0, 2)
        tip0 = observe(params, tensions)[0]
        measured = tip0 + H @ truth + rng.normal(0.0, SIGMA, 3)
        step = est.step(t, tensions, None, measured)
        if last is not None:
            P = P + np.eye(2) * rate ** 2 * (t - last)
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (measured - tip0 - H @ x)
        P = (np.eye(2) - K @ H) @ P
        last = t
        assert step.accepted
        np.testing.assert_allclose(step.estimate, x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(est.covariance, P, rtol=1e-6, atol=1e-14)
    # 60 samples of 0.5 mm noise: the shift is found to a fraction of a millimetre.
    assert np.all(np.abs(x - truth) < 4 * np.sqrt(np.diag(P)))


def test_drift_is_tracked_to_the_noise_floor():
    """ei_scale 1 -> 1.15 over 50 s: online at the floor, open loop several times it."""
    params = ArmParams()
    drift = [Drift(select(params, ['ei_scale'])[0], 1.0, 1.15)]
    params, recording = _recording(duration=50.0, drift=drift)
    run, after, online, open_loop = _scored(params, recording)
    assert rms(online) <= 1.2 * FLOOR
    assert rms(open_loop) >= 2.5 * FLOOR
    assert run.final['ei_scale'] == pytest.approx(1.15, abs=0.02)
    assert not run.frozen and not any(run.at_bound)


def test_clean_recording_band_covers_truth_and_costs_nothing():
    """No drift: the 95 % band holds the true 1.0 and online is within 2 % of open loop."""
    params, recording = _recording(seed=5)
    run, after, online, open_loop = _scored(params, recording)
    inside = np.abs(run.estimates[after, 0] - 1.0) <= 1.96 * run.sigmas[after, 0]
    assert inside.mean() >= 0.9
    assert abs(run.final['ei_scale'] - 1.0) <= 1.96 * run.final_sigma()['ei_scale']
    assert rms(online) <= 1.02 * rms(open_loop)
    assert run.counts['gated'] <= 0.01 * run.stamps.size


def test_unexplained_offset_is_gated_not_learned():
    """A 3 cm jump of every sample is gated, the estimate untouched; health goes ERROR."""
    params = ArmParams()
    est = OnlineEstimator(params, ['ei_scale'], sigma_m=SIGMA, freeze_after_s=1.0)
    tensions = np.array([6.0, 1.0])
    tip = observe(params, tensions)[0] + np.array([0.03, 0.0, 0.0])
    steps = [est.step(0.02 * i, tensions, None, tip) for i in range(150)]
    assert all(not s.accepted for s in steps)
    assert est.counts['gated'] + est.counts['frozen'] == 150
    assert steps[-1].estimate[0] == 1.0
    assert steps[-1].health.level == 'ERROR' and est.frozen


def test_covariance_matches_monte_carlo():
    """J_T S_T J_T^T + J_p S_p J_p^T against sampled tension noise and parameters."""
    params = load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml'))
    tensions = np.array([6.0, 2.0, 1.0])
    sigma_t, sigma_p = 0.05, 0.02
    rng = np.random.default_rng(11)
    n = 1500
    tips = np.array([observe(params, tensions + rng.normal(0.0, sigma_t, 3))[0]
                     for _ in range(n)])
    scale = select(params, ['ei_scale'])[0]
    tips_p = np.array([observe(scale.apply(params, 1.0 + rng.normal(0.0, sigma_p)),
                               tensions)[0] for _ in range(n)])
    for samples, cov in ((tips, tip_covariance(params, tensions, tension_sigma_n=sigma_t)),
                         (tips_p, tip_covariance(params, tensions, names=['ei_scale'],
                                                 parameter_cov=[[sigma_p ** 2]]))):
        sampled = np.cov(samples.T)
        # A variance from n samples has a relative standard error of sqrt(2 / n) = 3.7 %.
        assert np.trace(cov) == pytest.approx(np.trace(sampled), rel=4 * np.sqrt(2 / n))
        top = np.linalg.eigh(cov)[1][:, -1]
        assert top @ sampled @ top == pytest.approx(top @ cov @ top, rel=4 * np.sqrt(2 / n))
        assert np.linalg.norm(sampled - cov) <= 0.15 * np.linalg.norm(cov)


def test_drift_applies_the_value_of_its_time():
    """The first and last chunks of a drift equal recordings at those constant values."""
    params = ArmParams()
    stamps, tensions = controller_profile(10.0, 1.0, 8.0, seed=1)
    drift = Drift(select(params, ['ei_scale'])[0], 1.0, 1.2)
    drifted = simulate(params, stamps, tensions, seed=2, drift=[drift])
    span = stamps[-1] - stamps[0]
    for k, rows in ((0, drifted.tracker_stamps < stamps[0] + span / DRIFT_CHUNKS),
                    (DRIFT_CHUNKS - 1,
                     drifted.tracker_stamps >= stamps[-1] - span / DRIFT_CHUNKS)):
        value = drift.at((k + 0.5) / DRIFT_CHUNKS)
        fixed = simulate(params.replace(ei_scale=value), stamps, tensions, seed=2)
        assert rows.any()
        np.testing.assert_allclose(drifted.tip[rows], fixed.tip[rows], rtol=0, atol=1e-9)
    # The middle is neither: the drift moved the tip by far more than the noise.
    fixed = simulate(params, stamps, tensions, seed=2)
    assert np.max(np.abs(drifted.tip - fixed.tip)) > 5 * SIGMA


def test_simulate_drift_cli(tmp_path, capsys):
    """--drift on a 3-D file records and describes it; an unknown name is one line."""
    path = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
    out = tmp_path / 'bag'
    assert main(['simulate', '--params', path, '--profile', 'controller', '--duration', '8',
                 '--drift', 'tendon_bias.tendon_1=0:0.3', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'SYNTHETIC' in text and 'tendon_bias.tendon_1 0->0.3' in text
    assert main(['simulate', '--drift', 'stiffness=1:2', '--out', str(tmp_path / 'x')]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'ei_scale' in err and 'stiffness' in err
    assert not (tmp_path / 'x').exists()


def test_replay_online_cli(tmp_path, capsys):
    """Write the three keys and the band plot with --online; unknown names write nothing."""
    bag = tmp_path / 'bag'
    assert main(['simulate', '--profile', 'controller', '--duration', '12', '--drift',
                 'ei_scale=1.0:1.15', '--out', str(bag)]) == 0
    out = tmp_path / 'replay'
    assert main(['replay', str(bag), '--online', 'stiffness_scale', '--online-settle', '3',
                 '--out', str(out)]) == 0
    report = json.loads((out / 'replay.json').read_text())
    assert set(report['online_tip_error_m']) == {'mean', 'rms', 'max'}
    assert report['online_tip_error_m']['rms'] < 0.6 * report['open_loop_tip_error_m']['rms']
    assert list(report['online_final']) == ['ei_scale']
    assert report['online']['samples'] > 0 and (out / 'online.png').is_file()
    plain = tmp_path / 'plain'
    assert main(['replay', str(bag), '--no-plots', '--out', str(plain)]) == 0
    without = json.loads((plain / 'replay.json').read_text())
    assert 'online_tip_error_m' not in without and 'online' not in without
    assert without['tip_error_m'] == report['tip_error_m']
    capsys.readouterr()
    bad = tmp_path / 'bad'
    assert main(['replay', str(bag), '--online', 'ei_scale,time_offset', '--out',
                 str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'time_offset' in err and 'ei_scale' in err
    assert not bad.exists()


def test_run_online_counts_solver_failures_and_nan():
    """A sample without a prediction or with a NaN tip is counted and changes nothing."""
    params = ArmParams()
    est = OnlineEstimator(params, ['ei_scale'], sigma_m=SIGMA)
    tensions = np.array([[3.0, 1.0], [3.0, 1.0]])
    tip = np.array([observe(params, tensions[0])[0], [np.nan, 0.0, 0.0]])
    run = run_online(est, [0.0, 0.02], tensions, np.ones((2, 2)), tip)
    assert run.counts['updated'] == 1 and run.counts['not_finite'] == 1
    assert run.estimates[1, 0] == run.estimates[0, 0]
    assert 'tendon_friction' in EFFECTS


def test_reused_jacobian_is_the_every_sample_filter():
    """The relinearisation policy: the same estimates as a Jacobian per sample, fewer solves."""
    params = ArmParams()
    drift = [Drift(select(params, ['ei_scale'])[0], 1.0, 1.15)]
    params, recording = _recording(duration=30.0, drift=drift, seed=4)
    prediction = predict(params, recording)
    runs, jacobians = [], []
    for every, moved in ((1, 0.0), (RELINEARISE_EVERY, RELINEARISE_M)):
        estimator = OnlineEstimator(params, ['ei_scale'], sigma_m=SIGMA,
                                    relinearise_every=every, relinearise_m=moved)
        made = [0]
        jacobian = estimator._jacobian

        def counted(*args, jacobian=jacobian, made=made):
            made[0] += 1
            return jacobian(*args)
        estimator._jacobian = counted
        runs.append(track_recording(estimator, recording, prediction))
        jacobians.append(made[0])
    every_sample, reused = runs
    assert jacobians[0] == every_sample.stamps.size
    assert jacobians[1] < 0.6 * jacobians[0]
    # The two filters differ by far less than either's uncertainty, throughout.
    gap = np.abs(reused.estimates[:, 0] - every_sample.estimates[:, 0])
    assert np.max(gap / every_sample.sigmas[:, 0]) < 0.1
    assert np.allclose(reused.sigmas, every_sample.sigmas, rtol=0.05)
