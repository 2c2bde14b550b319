"""Stiffness-law calibration (eq. 33-36) on SYNTHETIC recordings with known laws."""
from dataclasses import replace
import math

import numpy as np
import pytest
from scipy.stats import chi2

from softarm_model.analysis.calibrate import (calibrate, CalibrationError, fit_law, fit_trial,
                                              law_degree, trials_from_recordings)
from softarm_model.analysis.simulate import hold_profile, Noise, simulate, sweep_levels
from softarm_model.model import ArmParams, solve, StiffnessLaw

PAPER = ArmParams()
# A different arm: stiffer in bending growth, softer axially, quadratic AE.
OTHER = ArmParams(ei=StiffnessLaw((0.0022, 0.02)), ae=StiffnessLaw((4.0, 30.0, 90.0)))
# The "before" state: tension-independent laws far from either truth.
START = ArmParams(ei=StiffnessLaw.constant(0.03), ae=StiffnessLaw.constant(300.0))
LEVELS = np.linspace(1.4, 11.0, 10)   # 1.4 N ~ the arm's weight: little axial force


def record(truth, levels=LEVELS, second=None, seed=1, hold_s=1.5, **kwargs):
    """Record SYNTHETIC holds at ``levels`` (1.5 s each, 0.5 s ramps)."""
    stamps, tensions = hold_profile(levels, hold_s=hold_s, ramp_s=0.5, second=second)
    return simulate(truth, stamps, tensions, seed=seed, **kwargs)


def mahalanobis(fit, truth_law):
    """Squared distance of the fitted coefficients from the true ones, in their covariance."""
    diff = np.array(fit.coefficients) - np.array(truth_law.coefficients)
    return float(diff @ np.linalg.inv(fit.covariance) @ diff)


def assert_recovered(fit, truth_law):
    """Check the true law lies in the fit's joint 99.9 % region and its pointwise band."""
    assert mahalanobis(fit, truth_law) < chi2.ppf(0.999, fit.degree + 1)
    grid = np.linspace(*fit.calibrated_range, 7)
    value, sd = fit.band(grid)
    assert np.all(np.abs(value - truth_law(grid)) < 3.5 * sd)


@pytest.fixture(scope='module')
def paper_run():
    """Calibrate the paper's laws from the constant-law start (two-stage, AE degree 5)."""
    rec = record(PAPER)
    return rec, calibrate([rec], START)


def test_paper_laws_recovered_within_intervals(paper_run):
    """Eq. (35) and the degree-5 eq. (36) come back inside their intervals."""
    _, cal = paper_run
    assert cal.method == 'two-stage' and cal.synthetic
    assert len(cal.trials) == 10
    assert_recovered(cal.ei, PAPER.ei)
    assert_recovered(cal.ae, PAPER.ae)
    # EI is tightly determined: slope 0.0013 to a few percent.
    slope_lo, slope_hi = cal.ei.ci95[0]
    assert slope_lo < 0.0013 < slope_hi and slope_hi - slope_lo < 0.1 * 0.0013
    assert cal.ei.calibrated_range == pytest.approx((1.4, 11.0), abs=0.05)
    assert cal.params.ae.calibrated_range == cal.ae.calibrated_range


def test_paper_degree_five_is_flagged_as_unsupported(paper_run):
    """Ten trials cannot resolve a fifth-order term: warn and suggest a lower degree."""
    _, cal = paper_run
    assert any('highest-order term is not resolved' in w for w in cal.warnings)
    assert 1 <= cal.ae.suggested_degree < 5


def test_tip_error_after_calibration_at_noise_floor(paper_run):
    """Held-out error falls from centimetres to the tracker noise floor (sqrt(3) sigma)."""
    rec, cal = paper_run
    held = cal.heldout
    floor = held['noise_floor_m']
    assert floor == pytest.approx(math.sqrt(3) * Noise().tracker_m, rel=0.1)
    assert held['before']['rms'] > 10 * floor
    assert held['after']['rms'] < 1.15 * floor
    # In-sample over every tracker sample (ramps too): the same floor.
    assert cal.in_sample[0]['after']['rms'] < 1.1 * floor
    # Every tracker sample inside the tension coverage is predicted.
    assert cal.in_sample[0]['after']['samples'] >= rec.tracker_stamps.size - 2


def test_low_tension_ae_poorly_determined():
    """At T ~ half the weight the mean axial force vanishes: AE is unobservable, EI is not."""
    rec = record(PAPER, [0.7, 5.0, 10.0], seed=2)
    trials, _ = trials_from_recordings([rec], START)
    fits = [fit_trial(START, t) for t in trials]
    low, mid, high = fits
    assert any(n.startswith('AE not observable') or n.startswith('AE poorly')
               for n in low.poorly_determined)
    # The profile interval at 0.7 N spans more than a factor 20 (open above) ...
    assert low.ae_ci95[1] > 20 * low.ae_ci95[0] and low.ae_ci95[0] < PAPER.ae(0.7)
    # ... while at 5 and 10 N AE is known to better than +-20 % and brackets the truth.
    for trial, fit in ((trials[1], mid), (trials[2], high)):
        assert not fit.poorly_determined
        assert fit.ae_ci95[1] < 1.5 * fit.ae_ci95[0]
        assert fit.ae_ci95[0] < PAPER.ae(trial.axial) < fit.ae_ci95[1]
    # EI is well determined at every tension (the tip's y and x give it).
    for trial, fit in zip(trials, fits):
        assert fit.ei_ci95[1] < 1.1 * fit.ei_ci95[0]
        assert fit.ei_ci95[0] < PAPER.ei(trial.bend) < fit.ei_ci95[1]


def test_per_trial_values_bracket_the_truth(paper_run):
    """Each trial's 95 % intervals hold the true EI and AE at its tension (most trials)."""
    _, cal = paper_run
    hits = [int(f.ei_ci95[0] < PAPER.ei(t.bend) < f.ei_ci95[1]) +
            int(f.ae_ci95[0] < PAPER.ae(t.axial) < f.ae_ci95[1])
            for t, f in zip(cal.trials, cal.trial_fits)]
    assert sum(hits) >= 17   # of 20 intervals at 95 %


def test_other_laws_two_tendons_with_markers():
    """A different arm driven by both tendons, with markers: laws on |T1-T2| and T1+T2."""
    t1 = np.array([2, 4, 6, 8, 10, 12, 3, 7, 11, 5.0])
    t2 = np.array([0, 1, 2, 0, 3, 1, 2, 0, 1, 3.0])
    rec = record(OTHER, t1, second=t2, seed=2, markers=4)
    # The simulator puts its markers on solver nodes and records where (metadata).
    assert 'marker_arc_positions' in rec.metadata
    cal = calibrate([rec], START, ae_law=2)
    assert np.allclose(cal.trials[0].marker_arc, rec.metadata['marker_arc_positions'])
    assert_recovered(cal.ei, OTHER.ei)
    assert_recovered(cal.ae, OTHER.ae)
    assert cal.ei.calibrated_range == pytest.approx((1.0, 11.0), abs=0.05)
    assert cal.ae.calibrated_range == pytest.approx((2.0, 13.0), abs=0.05)
    # Shapes agree with the model: chi2 of the 8 extra marker numbers per trial is noise.
    assert np.mean([f.chi2 for f in cal.trial_fits]) < 2 * 8
    assert cal.heldout['after']['rms'] < 1.15 * cal.heldout['noise_floor_m']
    # Markers make AE far better observed than the tip alone.
    tip_only = calibrate([replace(rec, markers=None, marker_stamps=None)], START, ae_law=2)
    assert np.median([f.log_cov[1, 1] for f in cal.trial_fits]) < \
        0.6 * np.median([f.log_cov[1, 1] for f in tip_only.trial_fits])


def test_joint_method_recovers_other_laws():
    """The direct joint fit gives the same laws, at least as precise as the two stages."""
    rec = record(OTHER, seed=3)
    staged = calibrate([rec], START, ae_law=2)
    joint = calibrate([rec], START, ae_law=2, method='joint')
    assert joint.method == 'joint'
    for fit, law in ((joint.ei, OTHER.ei), (joint.ae, OTHER.ae)):
        assert_recovered(fit, law)
    for a, b in ((joint.ei, staged.ei), (joint.ae, staged.ae)):
        assert np.all(np.diag(a.covariance) < 1.2 * np.diag(b.covariance))
    assert joint.heldout['after']['rms'] < 1.15 * joint.heldout['noise_floor_m']


def test_robust_to_outlier_tracker_samples():
    """5 % of tracker samples jump by 3 cm: rejected per hold, laws unharmed."""
    rec = record(OTHER, seed=4)
    rng = np.random.default_rng(7)
    bad = rng.random(rec.tracker_stamps.size) < 0.05
    tip = rec.tip.copy()
    angle = rng.uniform(0, 2 * np.pi, bad.sum())
    tip[bad, :2] += 0.03 * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    spoiled = replace(rec, tip=tip)
    cal = calibrate([spoiled], START, ae_law=2)
    in_holds = np.zeros(bad.size, bool)
    for t in cal.trials:
        in_holds[np.arange(bad.size)[(rec.tracker_stamps >= t.start) &
                                     (rec.tracker_stamps <= t.end)]] = True
    assert sum(t.outliers for t in cal.trials) == np.count_nonzero(bad & in_holds)
    assert_recovered(cal.ei, OTHER.ei)
    assert_recovered(cal.ae, OTHER.ae)
    # Each hold's mean tip sits on the noise-free model within its standard error.
    for t in cal.trials:
        exact = solve(OTHER, np.maximum(t.tensions, 0)).sensor
        assert np.all(np.abs(t.tip[:2] - exact) < 4.5 * t.tip_sem)
    # Without rejection the same holds are off by many standard errors: the test can tell.
    naive, _ = trials_from_recordings([spoiled], START, outlier_sigma=1e9)
    worst = max(np.max(np.abs(n.tip[:2] - solve(OTHER, np.maximum(n.tensions, 0)).sensor) /
                       t.tip_sem) for n, t in zip(naive, cal.trials))
    assert worst > 10


def test_robust_to_heavy_noise():
    """Four times the tracker noise: wider intervals that still hold the truth."""
    rec = record(OTHER, seed=5, noise=Noise(tracker_m=0.002, tension_n=0.06))
    cal = calibrate([rec], START, ae_law=2)
    assert_recovered(cal.ei, OTHER.ei)
    assert_recovered(cal.ae, OTHER.ae)
    assert cal.heldout['noise_floor_m'] == pytest.approx(math.sqrt(3) * 0.002, rel=0.1)
    assert cal.heldout['after']['rms'] < 1.1 * cal.heldout['noise_floor_m']


def test_unequal_samples_per_hold_weigh_trials():
    """Up and down through the same levels; the way down keeps a quarter of the samples."""
    levels = sweep_levels(2.0, 11.0, 6)
    rec = record(OTHER, levels, seed=6)
    stamps, tensions = hold_profile(levels, hold_s=1.5, ramp_s=0.5)
    peak = stamps[np.argmax(tensions[:, 0])]
    rng = np.random.default_rng(3)
    keep = (rec.tracker_stamps < peak) | (rng.random(rec.tracker_stamps.size) < 0.25)
    cal = calibrate([rec.subset(keep)], START, ae_law=2)
    assert len(cal.trials) == levels.size
    assert_recovered(cal.ei, OTHER.ei)
    assert_recovered(cal.ae, OTHER.ae)
    # A sparse hold's interval is wider than the dense one at the same level, by ~sqrt(n).
    for up, down in zip(range(5), range(levels.size - 1, 5, -1)):
        dense, sparse = cal.trials[up], cal.trials[down]
        assert dense.tensions[0] == pytest.approx(sparse.tensions[0], abs=0.05)
        expected = math.sqrt(dense.samples / sparse.samples)
        ratio = math.sqrt(cal.trial_fits[down].log_cov[0, 0] / cal.trial_fits[up].log_cov[0, 0])
        assert 0.85 * expected < ratio < 1.15 * expected


def test_fit_law_weighted_mean_and_birge_scaling():
    """Degree 0 is the weighted mean; over-dispersed trials widen the interval."""
    drives = np.array([1.0, 2.0, 3.0, 4.0])
    rel_var = np.array([0.01, 0.04, 0.01, 0.04]) ** 2
    values = np.array([100.0, 100.0, 100.0, 100.0])
    fit = fit_law('AE', 'axial', 0, drives, values, rel_var)
    assert fit.coefficients[0] == pytest.approx(100.0)
    expected_sd = 100.0 / math.sqrt(np.sum(1 / rel_var))
    assert math.sqrt(fit.covariance[0, 0]) == pytest.approx(expected_sd, rel=1e-9)
    scattered = values * (1 + np.array([0.1, -0.1, -0.1, 0.1]))
    wide = fit_law('AE', 'axial', 0, drives, scattered, rel_var)
    assert wide.birge > 10
    assert math.sqrt(wide.covariance[0, 0]) > 3 * expected_sd
    # An exact line through trials is recovered exactly.
    line = fit_law('EI', 'bend', 1, drives, 0.002 * drives + 0.03, rel_var)
    assert line.coefficients == pytest.approx((0.002, 0.03), rel=1e-9)


def test_law_forms():
    """Law forms by name or degree; nonsense is refused."""
    assert law_degree('constant') == 0 and law_degree('linear') == 1 and law_degree('5') == 5
    for bad in ('quintic', '2.5', -1, 9):
        with pytest.raises(ValueError):
            law_degree(bad)


def test_error_too_few_holds():
    """Three holds cannot give a degree-5 AE with one held out."""
    rec = record(PAPER, [2.0, 5.0, 8.0])
    with pytest.raises(CalibrationError, match=r'3 usable static holds.*need at least 7'):
        calibrate([rec], START)


def test_error_one_tension_level():
    """Holds all at 5 N (three recordings): the laws have nothing to vary over."""
    recs = [record(PAPER, [5.0], seed=s, hold_s=2.0) for s in range(3)]
    with pytest.raises(CalibrationError, match=r'one \|T1 - T2\| level \(5 N\)'):
        calibrate(recs, START, ei_law='constant', ae_law='constant')


def test_error_degree_beyond_levels():
    """Five levels swept twice: nine holds, but degree 5 needs six levels."""
    rec = record(PAPER, sweep_levels(2.0, 10.0, 5))
    with pytest.raises(CalibrationError, match=r'AE law of degree 5 needs .* 6 or more .* '
                                               r'the data have 5; choose a degree of at most 4'):
        calibrate([rec], START)


def test_error_no_tracker_data():
    """A recording without tracker poses names what is missing."""
    rec = record(PAPER, [2.0, 5.0])
    empty = replace(rec, tracker_stamps=np.zeros(0), tip=np.zeros((0, 3)),
                    tip_phi=np.zeros(0))
    with pytest.raises(CalibrationError, match='no tracker samples'):
        calibrate([empty], START)
    apart = replace(rec, tracker_stamps=rec.tracker_stamps + 1000.0)
    with pytest.raises(CalibrationError, match='none has tracker samples'):
        calibrate([apart], START)


def test_time_offset_selects_the_right_tracker_samples():
    """With a tracker clock offset, hold samples are taken where the arm really held."""
    truth = OTHER.replace(time_offset=0.3)
    rec = record(truth, seed=8)
    trials, _ = trials_from_recordings([rec], START.replace(time_offset=0.3))
    for t in trials:
        stamps = rec.tracker_stamps[t.tracker_index] - 0.3
        assert stamps.min() >= t.start and stamps.max() <= t.end
        expected = solve(truth, np.maximum(t.tensions, 0)).sensor
        assert np.hypot(*(t.tip[:2] - expected)) < 5 * np.hypot(*t.tip_sem)


def test_several_recordings_pool_their_holds():
    """Holds from two recordings (different noise) make one calibration; each keeps its noise."""
    low = record(OTHER, LEVELS[::2], seed=9)
    high = record(OTHER, LEVELS[1::2], seed=10, noise=Noise(tracker_m=0.001))
    cal = calibrate([low, high], START, ae_law=2)
    assert sorted({t.recording for t in cal.trials}) == [0, 1] and len(cal.trials) == 10
    noise = {t.recording: t.noise[0] for t in cal.trials}
    assert noise[0] == pytest.approx(0.0005, rel=0.15)
    assert noise[1] == pytest.approx(0.001, rel=0.15)
    assert_recovered(cal.ei, OTHER.ei)
    assert_recovered(cal.ae, OTHER.ae)
    assert len(cal.in_sample) == 2
