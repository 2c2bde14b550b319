"""Calibration stage 2: per trial, P = [AE, EI] minimising the tip error, eq. (33)-(34)."""
from dataclasses import dataclass
import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq, least_squares

from softarm_model.analysis.calibrate.common import FAILED_RESIDUAL, LOG_AE_BOUNDS, \
    LOG_EI_BOUNDS, Z95
from softarm_model.model import solve, StiffnessLaw


def observe(result, trials, rows):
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


def arm_input(trials):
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
            x = np.empty(len(x_hat))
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
    tensions, directions = arm_input([trial])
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
        return observe(result, [trial], [0])[0]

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
        for j in range(t_var.size):        # one tension per tendon
            if t_var[j] <= 0:
                continue
            step = np.zeros(t_var.size)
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
    dof = int(data.size - fit.x.size)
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
