"""Calibration stage 3: the EI and AE laws over the trials, eq. (35)-(36), two-stage or joint."""
from dataclasses import dataclass, field
import math

import numpy as np
from numpy.polynomial import polynomial as poly
from scipy.optimize import least_squares

from softarm_model.analysis.calibrate.common import CalibrationError, FAILED_RESIDUAL, \
    LEVEL_GAP_N, Z95
from softarm_model.analysis.calibrate.trial_fit import arm_input, observe
from softarm_model.model import solve, StiffnessLaw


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


def check_positive(fit):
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
    tensions, directions = arm_input(trials)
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
        predicted = np.concatenate(observe(result, trials, rows))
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
