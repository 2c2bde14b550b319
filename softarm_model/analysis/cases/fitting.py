"""Least squares of every marker over the cases, leave-one-case-out, and the errors."""
import math

import numpy as np
from scipy.optimize import least_squares

from softarm_model.analysis.cases.data import predict_cases, sessions_of
from softarm_model.analysis.cases.knobs import knob_session, KNOBS, LAW_KNOBS, LOG_KNOBS
from softarm_model.analysis.replay import error_stats
from softarm_model.model.effects import arm_params

FAILED_M = 0.5              # residual per coordinate of a case whose solve fails [m]
TOL = 1e-6                  # least-squares xtol and ftol (the gains are judged at 0.25 mm)


class Fitter:
    """
    Least squares of every marker over the cases, with a given set of knobs.

    A per-session knob (``knobs.knob_session``) applies to its session's cases only: when
    the cases come from two or more sessions, each session's cases are solved in their own
    batch with the shared knobs and that session's, so a knob of one session cannot move
    another session's prediction by a single bit. ``fixed``: {knob: value} applied before
    the fitted knobs and not fitted (a fold's calibration under a screened candidate).
    """

    def __init__(self, params, cases, knobs, extra=None, fixed=None):
        self.params, self.cases = params, cases
        self.table = dict(KNOBS, **LAW_KNOBS, **(extra or {}))
        self.knobs = tuple(knobs)
        self.fixed = dict(fixed or {})
        self.tensions = np.array([c.tensions for c in cases])
        self.directions = None if any(c.directions is None for c in cases) else \
            np.array([c.directions for c in cases])
        self.means = np.array([c.mean for c in cases])
        self.sessions = sessions_of(cases)
        self.rows_of = {s: np.array([i for i, c in enumerate(cases) if c.session == s])
                        for s in self.sessions}
        self.evaluations = 0
        self._solved = {}       # session: (knob values it sees, its predicted markers)

    @property
    def last_session(self):
        """Return the last session of the cases (the one ``params_for`` defaults to)."""
        return self.sessions[-1] if self.sessions else None

    def session_of(self, name):
        """Return the session of knob ``name``, None when it is shared."""
        return knob_session(self.table[name])

    def start(self):
        """Start values: scales at 1 (log 0), slopes and effects at their current values."""
        body = arm_params(self.params).body
        out = []
        for k in self.knobs:
            if k.endswith('_slope'):
                law = getattr(body, k.replace('_slope', '_law'))
                out.append(law[0] if len(law) == 2 else 0.0)
            elif k in KNOBS:
                out.append(KNOBS[k][1])
            elif callable(self.table[k][1]):
                out.append(self.table[k][1](self.params))
            else:
                out.append(self.table[k][1])
        return np.array(out, dtype=float)

    def _sees(self, name, session):
        """Return True when knob ``name`` applies to the cases of ``session``."""
        own = self.session_of(name)
        return own is None or own == session

    def apply(self, values, session=None):
        """
        Return the params of ``session`` with the knob values applied (``knobs`` order).

        The fixed knobs first, then the fitted ones; of the per-session knobs only those of
        ``session`` (None: the shared knobs alone).
        """
        params = self.params
        for name, value in list(self.fixed.items()) + list(zip(self.knobs, values)):
            if self._sees(name, session):
                params = self.table[name][3](params, value)
        return params

    def params_for(self, values, session=None):
        """Return the params of ``session`` (default: the last session of the cases)."""
        return self.apply(values, self.last_session if session is None else session)

    def predict(self, values, rows):
        """
        Predicted markers of the cases ``rows``.

        Every case is solved in one batch (warm starts between neighbours keep one branch),
        whichever rows are asked for: the tensions are inputs, not data, so a held-out
        case stays held out. Cases of two or more sessions: one batch per session, each
        with its session's params; a session whose knob values did not change since the
        last call is not solved again (the same inputs give the same bits).
        """
        self.evaluations += 1
        if len(self.sessions) < 2:
            return predict_cases(self.apply(values, self.last_session), self.tensions,
                                 self.directions)[np.asarray(rows)]
        points = np.full(self.means.shape, np.nan)
        values = np.asarray(values, dtype=float)
        for session, where in self.rows_of.items():
            seen = np.array([self._sees(k, session) for k in self.knobs], dtype=bool)
            key = values[seen].tobytes()
            cached = self._solved.get(session)
            if cached is None or cached[0] != key:
                directions = None if self.directions is None else self.directions[where]
                cached = (key, predict_cases(self.apply(values, session),
                                             self.tensions[where], directions))
                self._solved[session] = cached
            points[where] = cached[1]
        return points[np.asarray(rows)]

    def residual(self, values, rows):
        diff = self.predict(values, rows) - self.means[rows]
        return np.where(np.isfinite(diff), diff, FAILED_M).ravel()

    def active(self, rows):
        """Return a mask of the knobs the cases ``rows`` see (shared, or of their session)."""
        seen = {self.cases[i].session for i in np.asarray(rows, dtype=int)}
        return np.array([self.session_of(k) is None or self.session_of(k) in seen
                         for k in self.knobs], dtype=bool)

    def fit(self, rows, start=None):
        """
        Fit the knobs on the cases ``rows``; return (values, least-squares result).

        A per-session knob of a session none of ``rows`` belongs to stays at its start.
        """
        x0 = self.start() if start is None else np.asarray(start, dtype=float)
        lo = np.array([self.table[k][2][0] for k in self.knobs])
        hi = np.array([self.table[k][2][1] for k in self.knobs])
        x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
        rows = np.asarray(rows)
        on = self.active(rows) if self.knobs else np.zeros(0, dtype=bool)
        if not on.any():
            return x0, None
        if on.all():
            fit = least_squares(self.residual, x0, bounds=(lo, hi), args=(rows,),
                                diff_step=1e-4, x_scale='jac', xtol=TOL, ftol=TOL)
            return fit.x, fit

        def part(x):
            full = x0.copy()
            full[on] = x
            return self.residual(full, rows)

        fit = least_squares(part, x0[on], bounds=(lo[on], hi[on]), diff_step=1e-4,
                            x_scale='jac', xtol=TOL, ftol=TOL)
        values = x0.copy()
        values[on] = fit.x
        return values, fit

    def fit_all(self):
        """Fit on every case from a few starts of the slopes; return (values, result)."""
        rows = np.arange(len(self.cases))
        best = None
        starts = [None]
        if 'ei_slope' in self.knobs:
            at = self.knobs.index('ei_slope')
            for slope in (0.05, 0.1):
                x0 = self.start()
                x0[at] = slope
                starts.append(x0)
        for x0 in starts:
            values, fit = self.fit(rows, x0)
            if best is None or (fit is not None and fit.cost < best[1].cost):
                best = (values, fit)
        return best

    def heldout(self, full):
        """Leave-one-case-out: (predicted markers (cases, markers, 3), fold values)."""
        n = len(self.cases)
        points = np.full(self.means.shape, np.nan)
        folds = []
        for k in range(n):
            rows = np.array([i for i in range(n) if i != k])
            values, _ = self.fit(rows, full)
            folds.append(values)
            points[k] = self.predict(values, [k])[0]
        return points, np.array(folds)


def sample_errors(cases, points):
    """Per marker, the 3-D errors of every sample against its case's prediction [m]."""
    return [np.concatenate([np.linalg.norm(c.samples[:, j] - points[i, j], axis=-1)
                            for i, c in enumerate(cases)])
            for j in range(points.shape[1])]


def marker_stats(names, cases, points, length):
    """Per marker {name, mean, rms, max} [m] and the mean in % of the arm length."""
    out = []
    for name, errors in zip(names, sample_errors(cases, points)):
        stats = error_stats(errors)
        out.append({'name': name, 'mean': stats['mean'], 'rms': stats['rms'],
                    'max': stats['max'], 'mean_percent_length':
                    None if stats['mean'] is None else 100.0 * stats['mean'] / length})
    return out


def case_errors(cases, points):
    """Per case: mean over samples of the 3-D error of each marker [m] (cases, markers)."""
    return np.array([[np.mean(np.linalg.norm(c.samples[:, j] - points[i, j], axis=-1))
                      for j in range(points.shape[1])] for i, c in enumerate(cases)])


def ci95_half_widths(fit):
    """95 % intervals (half widths) of least-squares estimates from the Jacobian."""
    if fit is None or fit.jac is None:
        return None
    jac = np.asarray(fit.jac)
    dof = max(1, jac.shape[0] - jac.shape[1])
    sigma2 = 2.0 * fit.cost / dof
    try:
        cov = np.linalg.inv(jac.T @ jac) * sigma2
    except np.linalg.LinAlgError:
        return [None] * jac.shape[1]
    return [float(1.96 * math.sqrt(max(v, 0.0))) for v in np.diag(cov)]


def describe_knobs(fitter, values, ci):
    """Knob values in physical units with their 95 % half widths."""
    out = {}
    for k, (name, value) in enumerate(zip(fitter.knobs, values)):
        meaning = fitter.table[name][0]
        half = ci[k] if ci else None
        if name in LOG_KNOBS:
            out[name] = {'value': math.exp(value), 'meaning': meaning,
                         'ci95': None if half is None else
                         [math.exp(value - half), math.exp(value + half)]}
        else:
            out[name] = {'value': float(value), 'meaning': meaning,
                         'ci95': None if half is None else [value - half, value + half]}
    return out
