"""Issue 23's targets on short SYNTHETIC recordings: coverage, an unexpressible effect, band."""
import os

import numpy as np
import pytest
from scipy.stats import chi2
from softarm_model.analysis.online import observe, OnlineEstimator, tension_covariance, \
    tip_covariance
from softarm_model.analysis.recording import predict, Recording
from softarm_model.analysis.simulate import controller_profile, Noise, simulate
from softarm_model.model import ArmParams, load_params
from softarm_model.model.scalars import select

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIGMA_M = Noise().tracker_m         # 0.5 mm per axis
TENSION_N = Noise().tension_n       # 0.03 N
SETTLE_S = 10.0
EVERY = 10                          # coverage on every 10th tracker sample (5 Hz)
DURATION_S = 30.0
SEEDS = (1, 2)


def _arm3():
    return load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml'))


def _record(params, seed, duration, truth=None):
    """Return the recording and its noise-free tips (tracker noise 0 on the same seed)."""
    truth = params if truth is None else truth
    stamps, tensions = controller_profile(duration, 1.0, 10.0, seed=seed,
                                          tendons=len(params.tendon_names))
    noisy = simulate(truth, stamps, tensions, seed=seed)
    exact = simulate(truth, stamps, tensions, noise=Noise(tracker_m=0.0), seed=seed)
    assert np.array_equal(noisy.tracker_stamps, exact.tracker_stamps)
    return noisy, exact.tip


def _inside(residual, cov):
    """Return whether ``residual`` lies in the 95 % ellipsoid of ``cov`` (on its rank)."""
    w, V = np.linalg.eigh(cov)
    keep = w > 1e-12 * w[-1]
    z = (V.T @ residual)[keep]
    return float(np.sum(z * z / w[keep])) <= chi2.ppf(0.95, np.count_nonzero(keep))


def _covered(params, seed):
    """Run ei_scale online over a clean recording; the served tips' coverage, the band."""
    recording, exact = _record(params, seed, DURATION_S)
    prediction = predict(params, recording)
    est = OnlineEstimator(params, ['ei_scale'], sigma_m=SIGMA_M, tension_sigma_n=TENSION_N)
    online, open_loop, band = [], [], []
    for i, r in enumerate(np.flatnonzero(prediction.valid)):
        stamp = recording.tracker_stamps[r]
        tensions, directions = prediction.tensions[r], prediction.directions[r]
        late = stamp >= recording.start + SETTLE_S
        cov = est.tip_covariance(tensions, directions, stamp) if late and i % EVERY == 0 \
            else None
        step = est.step(stamp, tensions, directions, recording.tip[r])
        if cov is not None:
            online.append(_inside(exact[r] - step.predicted, cov))
            # Open loop: the true params, the load cells' noise alone.
            ol = tip_covariance(params, tensions, directions, TENSION_N)
            open_loop.append(_inside(exact[r] - prediction.sensor[r], ol))
        if late:
            band.append(abs(step.estimate[0] - 1.0) <= 1.96 * step.sigma[0])
    return np.array(online), np.array(open_loop), np.array(band), est


@pytest.fixture(scope='module')
def runs3():
    """Run the 3-tendon arm over one clean recording per seed."""
    params = _arm3()
    return [_covered(params, seed) for seed in SEEDS]


def test_coverage_of_the_served_tip_3d(runs3):
    """
    The noise-free tip lies in the served 95 % ellipsoid (chi-square 3 dof) 85-99 % of times.

    2 seeds x 100 samples (every 10th after 10 s of 30 s): 200 per row; independent samples
    would give 95 +- 3 % (2 sigma); the parameter error is shared over time, so the band is
    wider. Without the load cells' noise in the covariance coverage is 30-45 %, with it to
    first order only about 83 % (the thin axial direction near straight).
    """
    online = np.concatenate([r[0] for r in runs3])
    open_loop = np.concatenate([r[1] for r in runs3])
    assert online.size == open_loop.size >= 190
    assert 0.85 <= online.mean() <= 0.99
    assert 0.85 <= open_loop.mean() <= 0.99


def test_clean_estimate_inside_its_band_3d(runs3):
    """No drift: the true ei_scale 1.0 is inside the 95 % band after settling and at the end."""
    band = np.concatenate([r[2] for r in runs3])
    assert band.mean() >= 0.9
    for _, _, _, est in runs3:
        assert abs(est.x[0] - 1.0) <= 1.96 * np.sqrt(est.P[0, 0])
        assert not est.frozen and not est.at_bound.any()


def test_coverage_of_the_served_tip_planar():
    """Planar (z exact: 2 dof): 100 samples of one seed in 85-99 %; the band holds 1.0."""
    online, open_loop, band, est = _covered(ArmParams(), SEEDS[0])
    assert online.size >= 95
    assert 0.85 <= online.mean() <= 0.99
    assert 0.85 <= open_loop.mean() <= 0.99
    assert band.mean() >= 0.9


def test_second_order_tension_covariance_matches_monte_carlo():
    """Near straight (9, 5, 4 N) the axial variance is quadratic: J S J^T alone is far short."""
    params = _arm3()
    tensions = np.array([9.0, 5.0, 4.0])
    nominal = observe(params, tensions)[0]
    rng = np.random.default_rng(3)
    n = 800
    errors = np.array([observe(params, tensions + rng.normal(0.0, TENSION_N, 3))[0] - nominal
                       for _ in range(n)])
    sampled = errors.T @ errors / n                    # mean-square error about f(T)
    cov = tension_covariance(params, tensions, None, TENSION_N)
    thin = np.linalg.eigh(cov)[1][:, 0]
    # A variance from n samples has a relative standard error of about sqrt(2 / n) = 5 %.
    assert thin @ cov @ thin == pytest.approx(thin @ sampled @ thin, rel=0.3)
    assert np.trace(cov) == pytest.approx(np.trace(sampled), rel=4 * np.sqrt(2 / n))
    # The first-order term alone: the thin direction several times too narrow.
    first = tension_covariance(params, tensions, None, TENSION_N * 1e-3) * 1e6
    assert thin @ first @ thin < 0.3 * (thin @ sampled @ thin)


def _switched(params, truth, seed, duration, switch_s):
    """Tracker samples of ``params`` until ``switch_s`` from the start, then of ``truth``."""
    before, _ = _record(params, seed, duration)
    after, _ = _record(params, seed, duration, truth=truth)
    late = before.tracker_stamps >= before.start + switch_s
    return Recording(before.tension_stamps, before.tensions, before.tracker_stamps,
                     np.where(late[:, None], after.tip, before.tip),
                     np.where(late, after.tip_phi, before.tip_phi), None, None, True,
                     'switched', {}, None)


@pytest.mark.parametrize('what', ['payload', 'bump'])
def test_unexpressible_effect_is_flagged_not_learned_to_a_bound(what):
    """
    A 40 g payload or a tracker bumped 3 mm, switched on at 10 s, only ei_scale tracked.

    Health reaches WARN or ERROR within 5 s of the onset; ei_scale is not driven to a bound.
    (A hanging arm's tip weight is partly a stiffness: its moment about a bent section grows
    with the deflection, so ei_scale absorbs most of it and health returns to OK; a bumped
    tracker it cannot absorb: the estimate freezes.)
    """
    params = ArmParams()
    truth = params.replace(payload_mass=0.04) if what == 'payload' else \
        select(params, ['tracker_registration.dx_m'])[0].apply(params, 0.003)
    recording = _switched(params, truth, 4, 22.0, 10.0)
    prediction = predict(params, recording)
    est = OnlineEstimator(params, ['ei_scale'], sigma_m=SIGMA_M, tension_sigma_n=TENSION_N)
    onset = recording.start + 10.0
    first_alarm, values = None, []
    for r in np.flatnonzero(prediction.valid):
        stamp = recording.tracker_stamps[r]
        step = est.step(stamp, prediction.tensions[r], prediction.directions[r],
                        recording.tip[r])
        if stamp < onset:
            assert step.health.level == 'OK' or stamp < recording.start + 1.0
            continue
        values.append(step.estimate[0])
        if first_alarm is None and step.health.level != 'OK':
            first_alarm = stamp - onset
    assert first_alarm is not None and first_alarm <= 5.0
    lo, hi = select(params, ['ei_scale'])[0].bounds
    assert not est.at_bound.any()
    assert lo + 0.2 < min(values) and max(values) < hi - 0.2
    if what == 'bump':
        assert est.frozen and abs(est.x[0] - 1.0) < 0.1
