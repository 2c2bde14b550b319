"""
Stiffness-law calibration from static holds, eq. (33)-(36): arrays in, results out.

The paper's method (the default, ``method='two-stage'``): every hold is one trial; per trial,
P = [AE, EI] minimises the tip error (eq. 33-34) with tension-independent laws; then EI(T) is
a weighted least-squares polynomial over the trials (eq. 35, linear) and so is AE(T)
(eq. 36, fifth order). ``method='joint'`` instead fits the law coefficients directly to all
holds at once. MODEL.md: EI is attached to the bending drive |T1 - T2| and AE to the axial
drive T1 + T2 (the arm's tensions, after the tension bias). Held-out errors come from
leaving one trial out.
"""
from dataclasses import dataclass, field
import math

import numpy as np
from numpy.polynomial import polynomial as poly
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq, least_squares

from softarm_model.analysis import replay as replay_stats, robust
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import directions_at, predict
from softarm_model.analysis.replay import marker_arc_positions
from softarm_model.model import solve, StiffnessLaw

METHODS = ('two-stage', 'joint')
LAW_FORMS = {'constant': 0, 'linear': 1}
Z95 = 1.959963984540054
MIN_SCATTER_M = 1e-5       # floor on a robust scatter scale, so noiseless data keep samples
ROBUST_MIN = 5             # samples a hold needs before outliers are rejected
SEM_FLOOR_M = 1e-6         # floor on a hold's standard error of the mean tip
LEVEL_GAP_N = 0.1          # drives closer than this are one tension level
LOG_EI_BOUNDS = (math.log(1e-5), math.log(10.0))   # N m^2
LOG_AE_BOUNDS = (math.log(0.1), math.log(1e6))     # N
FAILED_RESIDUAL = 1e3      # whitened residual of a solve that failed (steers the fit away)


class CalibrationError(ValueError):
    """The data cannot support the requested calibration; the message names what is missing."""


def law_degree(form):
    """Return the polynomial degree of a law form: 'constant', 'linear' or an integer."""
    if isinstance(form, str) and form in LAW_FORMS:
        return LAW_FORMS[form]
    try:
        degree = int(form)
    except (TypeError, ValueError):
        raise ValueError(f'law form must be constant, linear or a degree 0-8, got {form!r}')
    if not 0 <= degree <= 8 or str(form).strip() not in (str(degree), f'{degree}.0'):
        raise ValueError(f'law degree must be an integer in 0-8, got {form!r}')
    return degree


@dataclass(frozen=True)
class Trial:
    """
    One static hold summarised for calibration (tracker and marker outliers removed).

    ``noise`` is the tracker's per-axis scatter pooled over every hold of the recording
    (one hold's own scatter from a few samples is itself too uncertain to weigh it by);
    the standard error of the hold's mean tip is noise / sqrt(samples).
    """

    recording: int             # index of the recording it came from
    start: float               # hold span on the tension clock [s]
    end: float
    tensions: np.ndarray       # (2,) mean measured tensions [N]
    tension_sem: np.ndarray    # (2,) standard error of those means [N]
    directions: np.ndarray     # (2,) tendon directions in force (+1 pulling, -1 releasing)
    bend: float                # bending drive |T1 - T2| on the arm [N]
    axial: float               # axial drive T1 + T2 on the arm [N]
    tracker_index: np.ndarray  # inlier tracker samples (indices into the recording)
    outliers: int              # tracker samples rejected as outliers
    tip: np.ndarray            # (3,) mean tracker position [m]
    tip_scatter: np.ndarray    # (3,) per-axis standard deviation of this hold's inliers [m]
    noise: np.ndarray          # (3,) pooled per-axis tracker scatter of the recording [m]
    markers: np.ndarray = None         # (k, 2) mean marker positions [m] or None
    marker_noise: np.ndarray = None    # (k, 2) pooled marker scatter [m]
    marker_samples: int = 0
    marker_arc: np.ndarray = None      # (k,) undeformed arc positions X of the markers [m]

    @property
    def samples(self):
        """Return the number of inlier tracker samples."""
        return int(self.tracker_index.size)

    @property
    def tip_sem(self):
        """Return the standard error of the mean tip (x, y) [m]."""
        return np.maximum(self.noise[:2] / math.sqrt(max(self.samples, 1)), SEM_FLOOR_M)

    def data(self):
        """Return the fitted observations (tip x, y, then markers) and their standard errors."""
        values, sem = [self.tip[:2]], [self.tip_sem]
        if self.markers is not None:
            values.append(self.markers.ravel())
            sem.append(np.maximum(self.marker_noise.ravel() /
                                  math.sqrt(max(self.marker_samples, 1)), SEM_FLOOR_M))
        return np.concatenate(values), np.concatenate(sem)


def _robust_summary(samples, outlier_sigma):
    """
    Mean, scatter and inlier mask of ``samples`` (n, d), rejecting > outlier_sigma MADs.

    The rule of ``analysis.robust`` with the hold's median pose as the smooth reference.
    Fewer than ROBUST_MIN samples cannot tell an outlier from the rest: all are kept.
    """
    inlier = np.ones(samples.shape[0], bool)
    if samples.shape[0] >= ROBUST_MIN:
        deviation = samples - np.median(samples, axis=0)
        inlier = ~robust.outlier_mask(deviation, robust.robust_scale(deviation, MIN_SCATTER_M),
                                      outlier_sigma)
    kept = samples[inlier]
    scatter = kept.std(axis=0, ddof=1) if kept.shape[0] > 1 else np.zeros(samples.shape[1])
    return kept.mean(axis=0), scatter, inlier


def _pooled(scatters, counts):
    """Pooled standard deviation from per-group scatters and sample counts."""
    dof = np.maximum(np.asarray(counts, dtype=float) - 1, 0)
    if not dof.sum():
        return np.zeros(np.shape(scatters)[1:])
    var = np.tensordot(dof, np.asarray(scatters) ** 2, axes=1) / dof.sum()
    return np.sqrt(var)


def _markers_in(rec, hold, time_offset, min_samples, outlier_sigma):
    """Robust mean marker positions (k, 2) in a hold, their scatter and count, or Nones."""
    if rec.markers is None or rec.marker_stamps is None:
        return None, None, 0
    m_arm = rec.marker_stamps - time_offset
    index = np.flatnonzero((m_arm >= hold.start) & (m_arm <= hold.end))
    if index.size < min_samples:
        return None, None, 0
    xy = rec.markers[index][..., :2]
    mean, spread, kept = _robust_summary(xy.reshape(index.size, -1), outlier_sigma)
    return mean.reshape(-1, 2), spread.reshape(-1, 2), int(np.count_nonzero(kept))


def trials_from_recordings(recordings, params, hold_options=None,
                           outlier_sigma=robust.OUTLIER_K,
                           min_samples=1, marker_arc=None, tracker_sigma=None, names=None):
    """
    Detect the holds of every recording and summarise each as a Trial.

    Tracker samples belong to a hold when their stamp minus ``params.time_offset`` lies in
    it. Markers sit at ``marker_arc`` [m], else at the recording's
    ``metadata['marker_arc_positions']``, else evenly spaced to the tip. ``names`` label
    the recordings in errors (e.g. bag paths). The tracker noise
    is ``tracker_sigma`` [m per axis] when given, else pooled from the holds. Returns
    (trials, skipped) where skipped lists {recording, start, end, reason}. Raises
    CalibrationError when a recording has no tension or no tracker data, or when the noise
    cannot be estimated (single-sample holds) and is not given.
    """
    trials, skipped = [], []
    for number, rec in enumerate(recordings):
        name = names[number] if names else f'recording {number}'
        if rec.tension_stamps.size < 3:
            raise CalibrationError(f'{name} has no tension samples (tendon_tensions): '
                                   'calibration needs the measured tensions')
        if rec.tracker_stamps.size == 0:
            raise CalibrationError(f'{name} has no tracker samples (tracker tip pose): '
                                   'calibration needs the measured tip')
        holds = find_holds(rec, **{'min_samples': 0, **(hold_options or {})})
        if not holds:
            continue
        arm_stamps = rec.tracker_stamps - params.time_offset
        middles = np.array([0.5 * (h.start + h.end) for h in holds])
        directions = directions_at(rec, middles, params.direction_threshold)
        # Repeated messages (same stamp and content) count once (analysis.robust).
        unique = ~robust.duplicate_mask(rec.tracker_stamps, rec.tip, rec.tip_phi)
        mine = []
        for hold, direction in zip(holds, directions):
            index = np.flatnonzero((arm_stamps >= hold.start) & (arm_stamps <= hold.end) &
                                   unique)
            if index.size < min_samples:
                skipped.append({'recording': number, 'start': hold.start, 'end': hold.end,
                                'reason': f'{index.size} tracker samples '
                                          f'(fewer than {min_samples})'})
                continue
            tip, scatter, inlier = _robust_summary(rec.tip[index], outlier_sigma)
            in_t = (rec.tension_stamps >= hold.start) & (rec.tension_stamps <= hold.end)
            measured = np.asarray(hold.tensions, dtype=float)
            arm = np.maximum(measured - params.tension_bias, 0.0)
            markers, m_scatter, m_count = _markers_in(rec, hold, params.time_offset,
                                                      min_samples, outlier_sigma)
            mine.append({
                'recording': number, 'start': hold.start, 'end': hold.end,
                'tensions': measured,
                'tension_sem': np.asarray(hold.tension_std) / math.sqrt(max(in_t.sum(), 1)),
                'directions': direction, 'bend': float(abs(arm[0] - arm[1])),
                'axial': float(arm.sum()), 'tracker_index': index[inlier],
                'outliers': int(index.size - inlier.sum()), 'tip': tip, 'tip_scatter': scatter,
                'markers': markers, 'marker_noise': m_scatter, 'marker_samples': m_count})
        if not mine:
            continue
        screened = sum(t['tracker_index'].size + t['outliers'] for t in mine
                       if t['tracker_index'].size + t['outliers'] >= ROBUST_MIN)
        if screened >= robust.MIN_SAMPLES:
            try:
                robust.check_usable(screened, sum(t['outliers'] for t in mine))
            except robust.TrackerFaultError as err:
                raise CalibrationError(f'{name}: {err}') from None
        with_markers = [t for t in mine if t['markers'] is not None]
        if len({t['markers'].shape for t in with_markers}) > 1:
            raise CalibrationError(f'{name}: the number of markers changes between holds')
        groups = [('tracker', mine, 'tip_scatter', lambda t: t['tracker_index'].size)]
        if with_markers:
            groups.append(('marker', with_markers, 'marker_noise',
                           lambda t: t['marker_samples']))
        noise = {}
        for kind, group, key, count in groups:
            if tracker_sigma is not None:
                noise[kind] = np.full(group[0][key].shape, float(tracker_sigma))
            elif sum(max(count(t) - 1, 0) for t in group):
                noise[kind] = _pooled([t[key] for t in group], [count(t) for t in group])
            else:
                raise CalibrationError(
                    f'{name}: every hold has a single {kind} sample, so the {kind} noise '
                    'cannot be estimated from the data; give it (--tracker-sigma)')
        noise, marker_noise = noise['tracker'], noise.get('marker')
        arc = None
        if with_markers:
            given = marker_arc if marker_arc is not None else \
                (rec.metadata or {}).get('marker_arc_positions')
            arc = marker_arc_positions(params.length, len(with_markers[0]['markers']), given)
        for t in mine:
            if t['markers'] is not None:
                t.update(marker_noise=marker_noise, marker_arc=arc)
            trials.append(Trial(noise=noise, **t))
    return trials, skipped


def _observe(result, trials, rows):
    """
    Model observations (tip x, y, then markers) for ``trials`` from a batch result.

    Marker positions between nodes use cubic Hermite interpolation with the exact slopes
    dx/dX = lambda cos(phi), dy/dX = lambda sin(phi) (eq. 14-15).
    """
    out = []
    for row, trial in zip(rows, trials):
        values = [np.atleast_2d(result.sensor)[row]]
        if trial.markers is not None:
            X = trial.marker_arc
            x, y, phi, lam = (np.atleast_2d(getattr(result, name))[row]
                              for name in ('x', 'y', 'phi', 'lam'))
            values.append(np.stack(
                [CubicHermiteSpline(result.X, x, lam * np.cos(phi))(X),
                 CubicHermiteSpline(result.X, y, lam * np.sin(phi))(X)], axis=-1).ravel())
        out.append(np.concatenate(values))
    return out


def _arm_input(trials):
    """Measured tensions (clipped at zero, as predict does) and directions of ``trials``."""
    return (np.maximum(np.array([t.tensions for t in trials]), 0.0),
            np.array([t.directions for t in trials]))


@dataclass(frozen=True)
class TrialFit:
    """Per-trial P = [AE, EI] (eq. 33-34) with 95 % intervals from the hold's scatter."""

    ei: float
    ae: float
    ei_ci95: tuple
    ae_ci95: tuple
    log_cov: np.ndarray      # covariance of (log EI, log AE)
    chi2: float              # whitened residual sum of squares at the optimum
    dof: int
    fit_error_m: float       # tip distance model - measured at the optimum
    poorly_determined: tuple  # human-readable notes, empty when well determined
    ok: bool

    @property
    def ei_var(self):
        """Variance of EI (delta method) [N^2 m^4]; inf when not observable."""
        return self.ei ** 2 * self.log_cov[0, 0]

    @property
    def ae_var(self):
        """Variance of AE (delta method) [N^2]; inf when not observable."""
        return self.ae ** 2 * self.log_cov[1, 1]


def _covariance(jac, sigma, extra_cov):
    """
    (J^T C^-1 J)^-1 with C = diag(sigma^2) + extra_cov; inf for unobservable parameters.

    When the information matrix is singular, the least informed parameter is declared
    unobservable and the rest are inverted without it.
    """
    inv_c = np.linalg.inv(np.diag(sigma ** 2) + extra_cov)
    fisher = jac.T @ inv_c @ jac
    size = fisher.shape[0]
    seen = np.ones(size, bool)
    cov = np.full((size, size), np.nan)
    np.fill_diagonal(cov, np.inf)
    while np.any(seen):
        sub = fisher[np.ix_(seen, seen)]
        if np.all(np.isfinite(sub)) and np.linalg.cond(sub) < 1e10:
            cov[np.ix_(seen, seen)] = np.linalg.inv(sub)
            break
        candidates = np.flatnonzero(seen)
        seen[candidates[np.argmin(np.diag(fisher)[candidates])]] = False
    return cov


def _profile_interval(chi2_of, x_hat, i, bounds, chi2_min):
    """
    95 % profile-likelihood interval of log-parameter ``i`` (the other one re-fitted).

    Used where the linearised interval is not trustworthy: a poorly determined value or one
    at its search bound. An end at the search bound is reported as 0 or inf.
    """
    j = 1 - i
    target = chi2_min + Z95 ** 2
    other = [x_hat[j]]

    def profile(v):
        def resid(u):
            x = np.empty(2)
            x[i], x[j] = v, u[0]
            return chi2_of(x)
        fit = least_squares(resid, [other[0]], bounds=([bounds[j][0]], [bounds[j][1]]),
                            diff_step=1e-4, max_nfev=30)
        other[0] = fit.x[0]
        return float(np.sum(fit.fun ** 2)) - target

    ends = []
    for direction, edge in ((-1, bounds[i][0]), (1, bounds[i][1])):
        other[0] = x_hat[j]
        inside, step, end = x_hat[i], 0.05, None
        while end is None:
            trial = x_hat[i] + direction * step
            if (trial - edge) * direction >= 0:
                trial = edge
            if profile(trial) > 0:
                lo, hi = sorted((inside, trial))
                end = brentq(profile, lo, hi, xtol=1e-3)
            elif trial == edge:
                end = -math.inf if direction < 0 else math.inf
            inside, step = trial, 2 * step
        ends.append(math.exp(end) if math.isfinite(end) else (0.0 if end < 0 else math.inf))
    return tuple(ends)


def fit_trial(params, trial, tension_sigma=0.0, poor_rel=0.15):
    """
    Fit constant EI and AE to one trial's mean tip (and markers), eq. (33)-(34).

    Least squares in log-parameters, whitened by the hold's standard errors. The interval
    adds the tension uncertainty (the hold's standard error and ``tension_sigma``) through
    the tip's sensitivity to tension. A relative standard error above ``poor_rel`` marks
    the value as poorly determined; its interval then comes from the profile likelihood.
    """
    tensions, directions = _arm_input([trial])
    data, sigma = trial.data()
    start = []
    for law, drive, bounds, fallback in ((params.ei, trial.bend, LOG_EI_BOUNDS, 0.03),
                                         (params.ae, trial.axial, LOG_AE_BOUNDS, 300.0)):
        value = float(law(drive))
        value = value if math.isfinite(value) and value > 0 else fallback
        start.append(float(np.clip(math.log(value), bounds[0] + 1e-6, bounds[1] - 1e-6)))
    previous = [None]

    def model(log_p, tension=tensions[0]):
        trial_params = params.replace(ei=StiffnessLaw.constant(math.exp(log_p[0])),
                                      ae=StiffnessLaw.constant(math.exp(log_p[1])))
        result = solve(trial_params, tension, directions=directions[0], initial=previous[0])
        if not result.ok:
            return None
        previous[0] = result
        return _observe(result, [trial], [0])[0]

    def residual(log_p):
        predicted = model(log_p)
        if predicted is None:
            return np.full(data.size, FAILED_RESIDUAL)
        return (predicted - data) / sigma

    bounds = (LOG_EI_BOUNDS, LOG_AE_BOUNDS)
    fit = least_squares(residual, start, jac='3-point', diff_step=1e-4,
                        bounds=tuple(zip(*bounds)), x_scale=1.0, xtol=1e-10, ftol=1e-12,
                        gtol=1e-12, max_nfev=200)
    best = model(fit.x)
    ok = best is not None
    # Sensitivity of the observations to each tension, for the tension part of the interval.
    extra = np.zeros((data.size, data.size))
    t_var = trial.tension_sem ** 2 + tension_sigma ** 2
    if ok:
        for j in range(2):
            if t_var[j] <= 0:
                continue
            step = np.zeros(2)
            step[j] = 0.01
            shifted = model(fit.x, tensions[0] + step)
            if shifted is not None:
                g = (shifted - best) / 0.01
                extra += np.outer(g, g) * t_var[j]
    at_bound = [min(abs(v - b) for b in bound) < 1e-3 for v, bound in zip(fit.x, bounds)]
    jac = fit.jac * sigma[:, None]          # d observation / d log-parameter
    log_cov = _covariance(jac, sigma, extra)
    for i in np.flatnonzero(at_bound):
        log_cov[i, :] = log_cov[:, i] = np.nan
        log_cov[i, i] = np.inf             # a value at the search bound carries no weight
    chi2 = float(np.sum(fit.fun ** 2))
    dof = int(data.size - 2)
    inflate = chi2 / dof if dof > 0 and chi2 / dof > 1 else 1.0
    log_cov = log_cov * inflate             # shape misfit beyond the noise widens intervals
    values = [math.exp(v) for v in fit.x]
    notes, cis = [], []
    for i, name in enumerate(('EI', 'AE')):
        sd = math.sqrt(log_cov[i, i])
        if at_bound[i]:
            notes.append(f'{name} not observable in this trial (at its search bound)')
        elif not math.isfinite(sd):
            notes.append(f'{name} not observable in this trial')
        elif sd > poor_rel:
            notes.append(f'{name} poorly determined (relative s.e. {sd:.0%})')
        if ok and (at_bound[i] or not sd <= poor_rel):
            cis.append(_profile_interval(lambda x: residual(x) / math.sqrt(inflate), fit.x, i,
                                         bounds, chi2 / inflate))
        else:
            cis.append((values[i] * math.exp(-Z95 * sd), values[i] * math.exp(Z95 * sd)))
    if not ok:
        notes.append('the solver failed at the optimum')
    error = float(np.hypot(*(best[:2] - data[:2]))) if ok else math.nan
    return TrialFit(ei=values[0], ae=values[1], ei_ci95=cis[0], ae_ci95=cis[1],
                    log_cov=log_cov, chi2=chi2, dof=dof, fit_error_m=error,
                    poorly_determined=tuple(notes), ok=ok)


def _to_power_basis(coef_s, center, half):
    """Map coefficients in s = (T - center) / half (lowest first) to T (lowest first): matrix."""
    size = len(coef_s)
    matrix = np.zeros((size, size))
    for k in range(size):
        column = poly.polypow([-center / half, 1.0 / half], k)
        matrix[:len(column), k] = column
    return matrix


def count_levels(drives):
    """Count distinct tension levels (drives closer than LEVEL_GAP_N are one level)."""
    drives = np.sort(np.asarray(drives, dtype=float))
    return int(drives.size and 1 + np.count_nonzero(np.diff(drives) > LEVEL_GAP_N))


@dataclass(frozen=True)
class LawFit:
    """A fitted stiffness law with coefficient covariance and its support diagnostics."""

    name: str                 # 'EI' or 'AE'
    drive: str                # 'bend' (|T1 - T2|) or 'axial' (T1 + T2)
    degree: int
    coefficients: tuple       # highest power first, in T (StiffnessLaw order)
    covariance: np.ndarray    # of those coefficients
    center: float             # scaled variable s = (T - center) / half
    half: float
    scaled: np.ndarray        # coefficients in s, lowest first
    scaled_cov: np.ndarray
    calibrated_range: tuple
    trials_used: int
    levels: int
    chi2: float
    dof: int
    birge: float              # factor applied to the covariance (max(1, chi2/dof))
    condition: float
    suggested_degree: int
    warnings: tuple = field(default_factory=tuple)

    @property
    def ci95(self):
        """95 % intervals of the coefficients (highest power first)."""
        sd = np.sqrt(np.diag(self.covariance))
        return [(c - Z95 * s, c + Z95 * s) for c, s in zip(self.coefficients, sd)]

    @property
    def law(self):
        """Return the StiffnessLaw with its calibrated range."""
        return StiffnessLaw(self.coefficients, self.calibrated_range)

    def band(self, tension):
        """Law value and its standard deviation at ``tension`` [N] (arrays)."""
        s = (np.asarray(tension, dtype=float) - self.center) / self.half
        basis = np.stack([s ** k for k in range(self.degree + 1)], axis=-1)
        value = basis @ self.scaled
        sd = np.sqrt(np.einsum('...i,ij,...j->...', basis, self.scaled_cov, basis))
        return value, sd


def _scaling(drives):
    lo, hi = float(np.min(drives)), float(np.max(drives))
    return 0.5 * (lo + hi), max(0.5 * (hi - lo), 1e-6)


def _law_fit(name, drive, degree, scaled, scaled_cov, center, half, drives, chi2, dof, birge,
             condition, suggested, notes):
    matrix = _to_power_basis(scaled, center, half)
    coef_low = matrix @ scaled
    cov_low = matrix @ scaled_cov @ matrix.T
    order = np.arange(degree, -1, -1)
    return LawFit(name=name, drive=drive, degree=degree,
                  coefficients=tuple(float(c) for c in coef_low[order]),
                  covariance=cov_low[np.ix_(order, order)], center=center, half=half,
                  scaled=np.asarray(scaled, dtype=float), scaled_cov=scaled_cov,
                  calibrated_range=(float(np.min(drives)), float(np.max(drives))),
                  trials_used=int(len(drives)), levels=count_levels(drives), chi2=chi2,
                  dof=dof, birge=birge, condition=condition, suggested_degree=suggested,
                  warnings=tuple(notes))


def _wls(s, values, weights, degree):
    basis = np.stack([s ** k for k in range(degree + 1)], axis=-1)
    root = np.sqrt(weights)
    design = basis * root[:, None]
    coef, *_ = np.linalg.lstsq(design, values * root, rcond=None)
    cov = np.linalg.pinv(design.T @ design)
    chi2 = float(np.sum((design @ coef - values * root) ** 2))
    return coef, cov, chi2, float(np.linalg.cond(design))


def _require_levels(name, drive, degree, drives):
    levels = count_levels(drives)
    label = {'bend': '|T1 - T2|', 'axial': 'T1 + T2'}[drive]
    if levels < 2:
        where = f' (all at {label} = {np.mean(drives):.3g} N)' if len(drives) else ''
        raise CalibrationError(
            f'{name}: {len(drives)} usable trials at one tension level only{where}; '
            f'calibration needs holds at two or more tension levels')
    if levels < degree + 1:
        raise CalibrationError(
            f'{name} law of degree {degree} needs trials at {degree + 1} or more distinct '
            f'{label} levels, the data have {levels}; choose a degree of at most {levels - 1}')
    return levels


def _support_notes(name, degree, levels, coef, cov, condition, choose):
    """Warnings when the data cannot support ``degree``; also the suggested degree."""
    notes = []
    if levels < degree + 3:
        notes.append(f'{name} degree {degree} from {levels} tension levels leaves '
                     f'{levels - degree - 1} degrees of freedom (want {degree + 3}+ levels)')
    if condition > 1e8:
        notes.append(f'{name} degree {degree}: the fit is ill-conditioned '
                     f'(condition number {condition:.1e})')
    lead_sd = math.sqrt(max(cov[-1, -1], 0.0))
    if degree > 0 and abs(coef[-1]) < 2.0 * lead_sd:
        notes.append(f'{name} degree {degree}: the highest-order term is not resolved by the '
                     f'data (|c| < 2 s.e.)')
    suggested = degree
    if notes:
        suggested = choose(min(degree, levels - 3))
        if suggested < degree:
            notes.append(f'the data support {name} degree {suggested} '
                         f'(--{name.lower()}-law {suggested})')
    return notes, suggested


def fit_law(name, drive, degree, drives, values, log_variances):
    """
    Weighted least-squares polynomial law over per-trial values (eq. 35-36).

    Each trial's variance is its relative variance (of the log value) times the fitted
    law's value squared, iterated, so that weights do not favour trials that happened to
    come out low. Trials whose value is not observable (infinite variance) get no weight.
    The coefficient covariance is scaled by the Birge ratio max(1, chi2/dof) when the
    trials scatter more than their intervals say.
    """
    drives, values, rel = (np.asarray(a, dtype=float) for a in (drives, values, log_variances))
    use = np.isfinite(rel) & (rel > 0) & np.isfinite(values) & (values > 0)
    drives, values, rel = drives[use], values[use], rel[use]
    levels = _require_levels(name, drive, degree, drives)
    center, half = _scaling(drives)
    s = (drives - center) / half

    def fitted(deg):
        scale = values
        for _ in range(4):
            coef, cov, chi2, cond = _wls(s, values, 1.0 / (scale ** 2 * rel), deg)
            model = np.polynomial.polynomial.polyval(s, coef)
            scale = np.where(model > 0, model, values)
        dof = drives.size - deg - 1
        birge = max(1.0, chi2 / dof) if dof > 0 else 1.0
        return coef, cov * birge, chi2, dof, birge, cond

    def choose(top):
        for deg in range(max(top, 0), 0, -1):
            coef, cov, *_ = fitted(deg)
            if abs(coef[-1]) >= 2.0 * math.sqrt(max(cov[-1, -1], 0.0)):
                return deg
        return 0

    coef, cov, chi2, dof, birge, cond = fitted(degree)
    notes, suggested = _support_notes(name, degree, levels, coef, cov, cond, choose)
    if dof == 0:
        notes.append(f'{name}: as many coefficients as trials, so the scatter between trials '
                     'cannot be checked')
    return _law_fit(name, drive, degree, coef, cov, center, half, drives, chi2, dof, birge,
                    cond, suggested, notes)


def _check_positive(fit):
    lo, hi = fit.calibrated_range
    grid = np.linspace(lo, hi, 201)
    if np.any(fit.law(grid) <= 0):
        raise CalibrationError(
            f'the fitted {fit.name} law (degree {fit.degree}) is not positive on its '
            f'calibrated range [{lo:.3g}, {hi:.3g}] N; choose a lower degree')


def fit_two_stage(trials, trial_fits, ei_degree, ae_degree):
    """Fit the paper's second stage: EI and AE laws over the per-trial values (eq. 35-36)."""
    ok = [i for i, f in enumerate(trial_fits) if f.ok]
    ei = fit_law('EI', 'bend', ei_degree, [trials[i].bend for i in ok],
                 [trial_fits[i].ei for i in ok], [trial_fits[i].log_cov[0, 0] for i in ok])
    ae = fit_law('AE', 'axial', ae_degree, [trials[i].axial for i in ok],
                 [trial_fits[i].ae for i in ok], [trial_fits[i].log_cov[1, 1] for i in ok])
    return ei, ae


def fit_joint(params, trials, start):
    """
    Fit both laws' coefficients directly to every trial's tip (and markers) at once.

    ``start`` is an (EI, AE) pair of LawFits giving degrees, scaling and the initial guess
    (the two-stage result). Returns the refined pair with covariances from the Jacobian.
    """
    ei0, ae0 = start
    tensions, directions = _arm_input(trials)
    data = [t.data() for t in trials]
    values = np.concatenate([d[0] for d in data])
    sigma = np.concatenate([d[1] for d in data])
    split = ei0.degree + 1
    theta0 = np.concatenate([ei0.scaled, ae0.scaled])
    scale = np.concatenate([np.sqrt(np.maximum(np.diag(ei0.scaled_cov), 0)),
                            np.sqrt(np.maximum(np.diag(ae0.scaled_cov), 0))])
    scale = np.where(np.isfinite(scale) & (scale > 0), scale,
                     np.maximum(np.abs(theta0), 1e-6))
    rows = list(range(len(trials)))

    def laws(theta):
        out = []
        for fit, coef in ((ei0, theta[:split]), (ae0, theta[split:])):
            low = _to_power_basis(coef, fit.center, fit.half) @ coef
            out.append(StiffnessLaw(tuple(low[::-1])))
        return out

    def residual(z):
        theta = theta0 + z * scale
        ei_law, ae_law = laws(theta)
        try:
            result = solve(params.replace(ei=ei_law, ae=ae_law), tensions,
                           directions=directions)
        except ValueError:
            return np.full(values.size, FAILED_RESIDUAL)
        predicted = np.concatenate(_observe(result, trials, rows))
        out = (predicted - values) / sigma
        return np.where(np.isfinite(out), out, FAILED_RESIDUAL)

    fit = least_squares(residual, np.zeros(theta0.size), jac='3-point', diff_step=1e-3,
                        xtol=1e-10, ftol=1e-12, gtol=1e-10, max_nfev=100)
    theta = theta0 + fit.x * scale
    jac = fit.jac / scale[None, :]
    chi2 = float(np.sum(fit.fun ** 2))
    dof = int(values.size - theta.size)
    birge = max(1.0, chi2 / dof) if dof > 0 else 1.0
    cov = np.linalg.pinv(jac.T @ jac) * birge
    out = []
    for fit0, part, sub in ((ei0, slice(0, split), theta[:split]),
                            (ae0, slice(split, None), theta[split:])):
        drives = [getattr(t, fit0.drive) for t in trials]
        notes = list(fit0.warnings)
        out.append(_law_fit(fit0.name, fit0.drive, fit0.degree, sub, cov[part, part],
                            fit0.center, fit0.half, drives, chi2, dof, birge,
                            fit0.condition, fit0.suggested_degree, notes))
    return tuple(out)


def error_stats(errors):
    """Replay's statistics {mean, rms, p95, max} of tip distances [m], plus ``samples``."""
    errors = np.asarray(errors, dtype=float)
    return {**replay_stats.error_stats(errors), 'samples': int(np.isfinite(errors).sum())}


def sample_errors(params, recording, index=None, keep_nan=False):
    """
    Tip distances of the tracker samples (the replay metric, through ``predict``).

    ``index`` restricts to those tracker samples (sorted). Samples the model cannot predict
    are dropped, or NaN with ``keep_nan``.
    """
    rec = recording
    if index is not None:
        mask = np.zeros(recording.tracker_stamps.size, bool)
        mask[index] = True
        rec = recording.subset(mask)
    prediction = predict(params, rec)
    errors = replay_stats.tip_errors(rec.tip, prediction.sensor)
    return errors if keep_nan else errors[prediction.valid]


@dataclass(frozen=True)
class Calibration:
    """Everything ``calibrate`` found: trials, fits, laws, calibrated params, held-out errors."""

    method: str
    params: object            # calibrated ArmParams
    base: object              # ArmParams before calibration
    trials: list
    trial_fits: list
    ei: LawFit
    ae: LawFit
    heldout: dict
    in_sample: list           # per recording {'before': stats, 'after': stats}
    skipped: list
    warnings: list
    synthetic: bool

    def to_dict(self):
        """Return a JSON-ready summary (the report)."""
        def law(fit):
            return {'law': fit.name, 'drive': {'bend': '|T1 - T2|',
                                               'axial': 'T1 + T2'}[fit.drive],
                    'degree': fit.degree, 'coefficients': list(fit.coefficients),
                    'ci95': [list(c) for c in fit.ci95],
                    'covariance': fit.covariance.tolist(),
                    'calibrated_range': list(fit.calibrated_range),
                    'trials_used': fit.trials_used, 'levels': fit.levels,
                    'chi2_per_dof': fit.chi2 / fit.dof if fit.dof > 0 else None,
                    'birge_factor': fit.birge, 'condition_number': fit.condition,
                    'suggested_degree': fit.suggested_degree, 'warnings': list(fit.warnings)}
        trials = []
        for number, (t, f) in enumerate(zip(self.trials, self.trial_fits)):
            trials.append({
                'trial': number, 'recording': t.recording, 'start': t.start, 'end': t.end,
                'tensions': t.tensions.tolist(), 'bend_drive': t.bend, 'axial_drive': t.axial,
                'directions': t.directions.tolist(), 'samples': t.samples,
                'outliers': t.outliers, 'tip': t.tip.tolist(),
                'tip_scatter': t.tip_scatter.tolist(), 'tracker_noise': t.noise.tolist(),
                'markers': None if t.markers is None else t.markers.tolist(),
                'EI': f.ei, 'EI_ci95': list(f.ei_ci95), 'AE': f.ae, 'AE_ci95': list(f.ae_ci95),
                'fit_error_m': f.fit_error_m, 'poorly_determined': list(f.poorly_determined),
                'heldout': self.heldout['per_trial'][number]})
        return {'synthetic': self.synthetic, 'method': self.method,
                'methods_available': list(METHODS), 'trials': trials, 'EI': law(self.ei),
                'AE': law(self.ae), 'heldout': {k: v for k, v in self.heldout.items()
                                                if k != 'per_trial'},
                'in_sample': self.in_sample, 'skipped_holds': self.skipped,
                'warnings': list(self.warnings)}


def _fit_laws(params, trials, trial_fits, ei_degree, ae_degree, method):
    ei, ae = fit_two_stage(trials, trial_fits, ei_degree, ae_degree)
    if method == 'joint':
        ei, ae = fit_joint(params, trials, (ei, ae))
    return ei, ae


def _inside(trial, others):
    """Tell whether both drives of ``trial`` lie within those of ``others``."""
    return all(min(getattr(o, d) for o in others) - LEVEL_GAP_N <= getattr(trial, d) <=
               max(getattr(o, d) for o in others) + LEVEL_GAP_N for d in ('bend', 'axial'))


def _heldout(recordings, base, trials, trial_fits, ei_degree, ae_degree, method):
    """
    Leave-one-trial-out tip errors before (base params) and after calibration.

    A trial outside the tension range of the others tests extrapolation, which the
    calibrated range already warns about; those are summarised apart.
    """
    per_trial, after, skipped, kept = [], {}, [], []
    for k, trial in enumerate(trials):
        rest = [i for i in range(len(trials)) if i != k]
        try:
            ei, ae = _fit_laws(base, [trials[i] for i in rest], [trial_fits[i] for i in rest],
                               ei_degree, ae_degree, method)
            loo = base.replace(ei=ei.law, ae=ae.law)
        except (CalibrationError, np.linalg.LinAlgError) as err:
            per_trial.append({'before_rms_m': None, 'after_rms_m': None, 'reason': str(err)})
            skipped.append(k)
            continue
        errors = sample_errors(loo, recordings[trial.recording], trial.tracker_index,
                               keep_nan=True)
        if not np.all(np.isfinite(errors)):
            per_trial.append({'before_rms_m': None, 'after_rms_m': None,
                              'reason': 'the laws fitted without this trial do not solve at '
                                        'its tensions (a stiffness <= 0 there)'})
            skipped.append(k)
            continue
        after[k] = errors
        kept.append(k)
        per_trial.append({'extrapolated': not _inside(trial, [trials[i] for i in rest])})
    if not kept:
        raise CalibrationError('no trial could be held out: every leave-one-out fit lacked '
                               'enough tension levels; record more holds')
    before = {}
    for number, rec in enumerate(recordings):
        mine = [k for k in kept if trials[k].recording == number]
        if not mine:
            continue
        index = np.sort(np.concatenate([trials[k].tracker_index for k in mine]))
        errors = np.full(rec.tracker_stamps.size, np.nan)
        errors[index] = sample_errors(base, rec, index, keep_nan=True)
        for k in mine:
            before[k] = errors[trials[k].tracker_index]
    for k in kept:
        per_trial[k].update(before_rms_m=error_stats(before[k])['rms'],
                            after_rms_m=error_stats(after[k])['rms'])
    inner = [k for k in kept if not per_trial[k]['extrapolated']]
    outer = [k for k in kept if per_trial[k]['extrapolated']]
    if not inner:
        raise CalibrationError('every trial lies at the edge of the tension range, so none '
                               'can be held out within it; record holds between the extremes')
    floor_sq = np.concatenate([np.full(trials[k].samples, np.sum(trials[k].noise ** 2))
                               for k in inner])

    def pooled(errors, ks):
        return error_stats(np.concatenate([errors[k] for k in ks]) if ks else [])

    return {'scheme': 'leave-one-trial-out, trials inside the range of the others',
            'trials': len(inner), 'skipped_trials': skipped,
            'before': pooled(before, inner), 'after': pooled(after, inner),
            'noise_floor_m': float(np.sqrt(np.mean(floor_sq))),
            'extrapolation': {'trials': outer, 'before': pooled(before, outer),
                              'after': pooled(after, outer)},
            'per_trial': per_trial}


def calibrate(recordings, params, ei_law='linear', ae_law=5, method='two-stage',
              hold_options=None, marker_arc=None, outlier_sigma=robust.OUTLIER_K,
              tracker_sigma=None,
              tension_sigma=0.0, poor_rel=0.15, names=None):
    """
    Calibrate the EI and AE laws from the static holds of ``recordings``.

    ``params`` supplies every other parameter (kept) and the starting laws (the "before").
    Raises CalibrationError when the data cannot support the calibration.
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {METHODS}, got {method!r}')
    ei_degree, ae_degree = law_degree(ei_law), law_degree(ae_law)
    if not recordings:
        raise CalibrationError('no recordings given')
    trials, skipped = trials_from_recordings(recordings, params, hold_options, outlier_sigma,
                                             marker_arc=marker_arc,
                                             tracker_sigma=tracker_sigma, names=names)
    found = len(trials) + len(skipped)
    if not trials:
        raise CalibrationError(
            f'no usable static holds: found {found} holds'
            + (' but none has tracker samples (does the tracker stream overlap the tension '
               'stream?)' if found else ' (tensions never stay steady; check --hold-window '
               'and --hold-tolerance)'))
    need = max(ei_degree, ae_degree) + 2
    if len(trials) < need:
        raise CalibrationError(
            f'{len(trials)} usable static holds; EI degree {ei_degree} and AE degree '
            f'{ae_degree} with one trial held out need at least {need}')
    for drive in ('bend', 'axial'):
        if count_levels([getattr(t, drive) for t in trials]) < 2:
            label = {'bend': '|T1 - T2|', 'axial': 'T1 + T2'}[drive]
            raise CalibrationError(
                f'all {len(trials)} holds are at one {label} level '
                f'({np.mean([getattr(t, drive) for t in trials]):.3g} N); calibration needs '
                'holds at two or more tension levels')
    trial_fits = [fit_trial(params, t, tension_sigma, poor_rel) for t in trials]
    ei, ae = _fit_laws(params, trials, trial_fits, ei_degree, ae_degree, method)
    for fit in (ei, ae):
        _check_positive(fit)
    calibrated = params.replace(ei=ei.law, ae=ae.law)
    heldout = _heldout(recordings, params, trials, trial_fits, ei_degree, ae_degree, method)
    in_sample = [{'before': error_stats(sample_errors(params, rec)),
                  'after': error_stats(sample_errors(calibrated, rec))} for rec in recordings]
    warnings = list(ei.warnings) + list(ae.warnings)
    poor = [i for i, f in enumerate(trial_fits) if f.poorly_determined]
    if poor:
        warnings.append(f'{len(poor)} of {len(trials)} trials poorly determined: '
                        + ', '.join(f'#{i} ({"; ".join(trial_fits[i].poorly_determined)})'
                                    for i in poor))
    return Calibration(method=method, params=calibrated, base=params, trials=trials,
                       trial_fits=trial_fits, ei=ei, ae=ae, heldout=heldout,
                       in_sample=in_sample, skipped=skipped, warnings=warnings,
                       synthetic=all(r.synthetic for r in recordings))
