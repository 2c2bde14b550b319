"""
The live loop's core: track slowly drifting parameters from tracker samples (issue 23).

``OnlineEstimator`` is an extended Kalman filter on a random-walk parameter state:

- **State**: the tracked scalars (model.scalars names, e.g. ``ei_scale``,
  ``tendon_bias.tendon_1``). Prior mean: their values in the params. Prior sigma: given
  per parameter (a calibration's 95 % interval half width / 1.96; the params file holds no
  intervals today), else ``PRIOR_FRACTION`` of the parameter's bound range.
- **Process noise**: a drift rate per parameter, sigma per sqrt(s) (a random walk; default
  ``DRIFT_FRACTION`` of the bound range per sqrt(s)), added for the time since the last
  update.
- **Measurement**: the tracker tip position (3) and, when given, the markers (3 each), with
  independent per-axis noise ``sigma_m`` (optionally plus the tension noise carried through
  the tension Jacobian). The prediction is the one prediction path of
  ``analysis.recording.predict`` for one sample: ``solve`` on the tensions through the
  registered tension hooks, then ``effects.sensor_pose`` (and ``register`` for markers).
- **Jacobian**: central finite differences of that prediction (one-sided at a bound),
  made anew when the prediction has moved more than ``relinearise_m`` in any coordinate
  since the last one, a tendon's direction (friction sign) has flipped, or
  ``relinearise_every`` samples have passed; in between the last one is reused. It sets
  the gain only, never the prediction; on a 50 Hz controller trajectory the defaults make
  half as many Jacobians and move the estimates by under 0.1 sigma (a test).
- **Gate**: a sample whose innovation's Mahalanobis distance exceeds the chi-square
  ``gate_probability`` quantile is rejected and counted; the estimator is untouched.
- **Bounds**: an estimate that reaches its bound is clipped to it, frozen and flagged.
- **Health**: the running mean, over ``health_window_s``, of |innovation|^2 / tr(R) (for
  the tip alone |r|^2 / floor^2, floor^2 the sum of the per-axis variances), each sample
  capped at the gate's value per coordinate so one spike cannot raise it alone. Below
  ``warn_ratio`` OK, below ``error_ratio`` WARN, else ERROR, with how long the level has
  held. ERROR for longer than ``freeze_after_s`` freezes every estimate (the tracked set
  cannot explain the residual); the predictions go on with the frozen values.

The innovation is the residual of the prediction made before the sample was seen (the
shape served at that time), so scoring it does not flatter the filter.
"""
from collections import deque
from dataclasses import dataclass
import math
import time

import numpy as np

from softarm_model.analysis.recording import predict, register
from softarm_model.analysis.replay import marker_arc_positions
from softarm_model.model import effects, solve
from softarm_model.model.effects import arm_params, EFFECTS
from softarm_model.model.scalars import select

PRIOR_FRACTION = 0.1        # default prior sigma: this fraction of the bound range
DRIFT_FRACTION = 0.002      # default drift rate: this fraction of the range per sqrt(s)
FD_FRACTION = 1e-3          # finite-difference step: this fraction of the bound range
RELINEARISE_EVERY = 10      # a new parameter Jacobian at least every this many samples
RELINEARISE_M = 5e-4        # ... and when the prediction has moved this much since [m]
TENSION_STEP_N = 1e-3       # finite-difference step of the tension Jacobian [N]
DEFAULT_SIGMA_M = 5e-4      # tracker noise per axis when none is given [m]
SIGMA_FLOOR_M = 1e-5        # smallest per-axis noise used (a planar tracker's exact z = 0)
GATE_PROBABILITY = 0.999
HEALTH_WINDOW_S = 2.0
WARN_RATIO = 2.0            # mean |r|^2 / floor^2 (RMS residual 1.4x the floor)
ERROR_RATIO = 4.0           # ... (RMS residual 2x the floor)
FREEZE_AFTER_S = 5.0
HEALTH_MIN_SAMPLES = 10     # the level stays OK until the window holds this many
# Kinds the estimator cannot track from one sample's tensions: a clock shift and a lag need
# the tension history.
UNTRACKABLE_KINDS = ('clock', 'history')
LEVELS = ('OK', 'WARN', 'ERROR')


@dataclass(frozen=True)
class Health:
    """Model health: OK / WARN / ERROR, the ratio to the noise floor, how long it has held."""

    level: str
    ratio: float        # running mean of |innovation|^2 / tr(R) over the window
    held_s: float       # time the level has held [s]
    samples: int        # samples in the window


@dataclass(frozen=True)
class Step:
    """One tracker sample through the estimator."""

    stamp: float
    estimate: np.ndarray    # (k,) after the sample
    sigma: np.ndarray       # (k,) standard deviations after the sample
    predicted: np.ndarray   # (3,) tip predicted before the sample was seen (NaN: no solve)
    residual: np.ndarray    # (3,) measured minus predicted tip
    distance2: float        # Mahalanobis distance^2 of the innovation (NaN: no solve)
    accepted: bool          # the sample updated the estimate
    reason: str             # 'updated', 'gated', 'frozen', 'solver_failed', 'not_finite'
    health: Health
    frozen: bool            # every estimate frozen (health)
    at_bound: tuple         # per parameter: frozen at a bound


@dataclass(frozen=True)
class OnlineRun:
    """The estimator over a recording: one row per tracker sample given to it."""

    names: tuple
    stamps: np.ndarray      # (n,)
    estimates: np.ndarray   # (n, k)
    sigmas: np.ndarray      # (n, k)
    predicted: np.ndarray   # (n, 3) tip before each sample (NaN: no solve)
    residual: np.ndarray    # (n, 3)
    accepted: np.ndarray    # (n,) bool
    level: np.ndarray       # (n,) index into LEVELS
    ratio: np.ndarray       # (n,) health ratio
    counts: dict            # reason -> samples
    final: dict             # name -> last estimate
    frozen: bool
    at_bound: tuple
    cpu_s: float            # process CPU time of the run [s]

    def final_sigma(self):
        """Return {name: last standard deviation}."""
        return {n: float(s) for n, s in zip(self.names, self.sigmas[-1])} if \
            self.sigmas.size else {}


def trackable(params, names):
    """Return the Scalars called ``names`` (one ValueError line listing the valid names)."""
    return select(params, names, exclude_kinds=UNTRACKABLE_KINDS, what='online parameter')


def observe(params, tensions, directions=None, markers=None, initial=None):
    """
    Predict one tracker sample: (tip (3,), markers (m, 3) or None, the SolveResult).

    ``tensions``: the measured tensions at the arm's stamp (params' tendon order);
    ``markers``: None, the arc positions [m] of planar flange markers, or True for the
    params' marker_points. The path of ``analysis.recording.predict``; NaN when the solve
    fails.
    """
    arm = arm_params(params)
    reaching = effects.hooked_tensions(params, np.maximum(np.asarray(tensions, float), 0.0))
    result = solve(arm, reaching, directions=directions, initial=initial)
    tip = np.zeros(3)
    if not result.ok:
        return np.full(3, np.nan), None, result
    if result.spatial:
        tip[:], _ = effects.sensor_pose(params, result.sensor, None)
    else:
        tip[:2] = effects.sensor_pose(params, result.sensor[None], result.phi[-1:])[0][0]
    points = None
    if markers is True:
        points = register(params, result.markers[:-1])
    elif markers is not None:
        points = np.zeros((len(markers), 3))
        axes = 3 if result.spatial else 2
        points[:, :axes] = register(params, result.points_at(np.asarray(markers, float)))
    return tip, points, result


def _vector(tip, points):
    return tip if points is None else np.concatenate([tip, np.ravel(points)])


def _defaults(scalars, given, fraction, what):
    given = dict(given or {})
    unknown = set(given) - {s.name for s in scalars}
    if unknown:
        raise ValueError(f'{what} for {", ".join(sorted(unknown))}, which are not tracked '
                         f'({", ".join(s.name for s in scalars)})')
    out = []
    for s in scalars:
        value = given.get(s.name, fraction * (s.bounds[1] - s.bounds[0]))
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f'{what} of {s.name} must be a finite number >= 0, got {value!r}')
        out.append(float(value))
    return np.array(out)


class OnlineEstimator:
    """An EKF on the tracked parameters of ``params`` (see the module docstring)."""

    def __init__(self, params, names, *, sigma_m=DEFAULT_SIGMA_M, prior_sigma=None,
                 drift_rate=None, relinearise_every=RELINEARISE_EVERY,
                 relinearise_m=RELINEARISE_M, gate_probability=GATE_PROBABILITY,
                 health_window_s=HEALTH_WINDOW_S, warn_ratio=WARN_RATIO,
                 error_ratio=ERROR_RATIO, freeze_after_s=FREEZE_AFTER_S, tension_sigma_n=0.0,
                 marker_arc=None):
        """
        Track ``names`` of ``params``.

        ``sigma_m``: tracker noise per axis [m] (a number or three); ``prior_sigma`` and
        ``drift_rate``: {name: sigma} and {name: sigma per sqrt(s)} (defaults: fractions of
        the bound range); ``tension_sigma_n``: load-cell noise [N] added to the measurement
        noise through the tension Jacobian (0: left out); ``marker_arc``: arc positions of
        planar flange markers (params with marker_points use those).
        """
        from scipy.stats import chi2
        self.scalars = trackable(params, list(names))
        self.names = tuple(s.name for s in self.scalars)
        self.base = params
        sigma = np.broadcast_to(np.asarray(sigma_m, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f'sigma_m must be finite and >= 0, got {sigma_m!r}')
        self.sigma_m = np.maximum(sigma, SIGMA_FLOOR_M)
        self.prior_sigma = _defaults(self.scalars, prior_sigma, PRIOR_FRACTION, 'prior_sigma')
        self.drift_rate = _defaults(self.scalars, drift_rate, DRIFT_FRACTION, 'drift_rate')
        self.bounds = np.array([s.bounds for s in self.scalars], dtype=float)
        self.prior = np.array([s.value(params) for s in self.scalars])
        outside = [s.name for s, v, (lo, hi) in zip(self.scalars, self.prior, self.bounds)
                   if not lo <= v <= hi]
        if outside:
            raise ValueError(f'online parameters {", ".join(outside)} start outside their '
                             f'bounds')
        if int(relinearise_every) < 1:
            raise ValueError(f'relinearise_every must be >= 1, got {relinearise_every!r}')
        if not relinearise_m >= 0.0:
            raise ValueError(f'relinearise_m must be >= 0, got {relinearise_m!r}')
        if not 0.0 < gate_probability < 1.0:
            raise ValueError(f'gate_probability must lie in (0, 1), got {gate_probability!r}')
        if not 0.0 < warn_ratio <= error_ratio:
            raise ValueError('warn_ratio and error_ratio must satisfy 0 < warn <= error')
        active = [s.name for s in EFFECTS.values() if s.kind == 'history' and
                  s.value(params) != s.null]
        if active:
            raise ValueError(f'online estimation does not apply history effects '
                             f'({", ".join(active)}) yet: switch them off')
        self.relinearise_every = int(relinearise_every)
        self.relinearise_m = float(relinearise_m)
        self.gate_probability = float(gate_probability)
        self._chi2 = chi2
        self._gates = {}
        self.window_s = float(health_window_s)
        self.warn_ratio, self.error_ratio = float(warn_ratio), float(error_ratio)
        self.freeze_after_s = float(freeze_after_s)
        self.tension_sigma_n = float(tension_sigma_n)
        self.marker_arc = None if marker_arc is None else np.asarray(marker_arc, float)
        self.steps = np.maximum(FD_FRACTION * (self.bounds[:, 1] - self.bounds[:, 0]), 1e-12)
        self.reset()

    def reset(self):
        """Go back to the prior: estimates, covariance, health, freezes and counts."""
        self.x = self.prior.copy()
        self.P = np.diag(self.prior_sigma ** 2)
        self.at_bound = np.zeros(len(self.scalars), bool)
        self.frozen = False
        self.frozen_reason = ''
        self.counts = {'updated': 0, 'gated': 0, 'frozen': 0, 'solver_failed': 0,
                       'not_finite': 0}
        self._last = None           # stamp of the last time propagation
        self._since = 0             # samples since the last Jacobian
        self._H = None
        self._linearised = None     # (prediction, directions) of the last Jacobian
        self._window = deque()
        self._window_sum = 0.0      # of the window's values (a running mean, O(1) a sample)
        self._level, self._level_since = 'OK', None
        self._warm = None
        self._params = self.base

    @property
    def params(self):
        """Return the params with the current estimates applied."""
        return self._params

    @property
    def covariance(self):
        """Return the estimates' covariance matrix, k by k (a copy)."""
        return self.P.copy()

    def estimates(self):
        """Return {name: current estimate}."""
        return {n: float(v) for n, v in zip(self.names, self.x)}

    def served_covariance(self, stamp=None):
        """
        Return the estimates' covariance for a prediction at ``stamp`` (k by k).

        ``covariance`` plus the random walk since the last update (the drift rates; none for
        an estimate frozen at its bound): what the parameters of the shape served at
        ``stamp`` are uncertain by. ``stamp`` None: no time added.
        """
        P = self.P.copy()
        if stamp is not None and self._last is not None and P.size:
            dt = max(float(stamp) - self._last, 0.0)
            P[np.diag_indices_from(P)] += np.where(self.at_bound, 0.0,
                                                   self.drift_rate ** 2) * dt
        return P

    def tip_covariance(self, tensions, directions=None, stamp=None, tension_sigma_n=None):
        """
        Return the 3x3 covariance of the tip served now from ``tensions`` [m^2].

        ``tip_covariance`` of the current params with ``served_covariance(stamp)`` and the
        load-cell noise ``tension_sigma_n`` (default the estimator's own). Online this is
        the covariance to publish beside the shape (``tip_pose_cov``).
        """
        sigma_t = self.tension_sigma_n if tension_sigma_n is None else tension_sigma_n
        return tip_covariance(self._params, tensions, directions, sigma_t, self.names,
                              self.served_covariance(stamp))

    def _apply(self, values):
        params = self.base
        for s, v in zip(self.scalars, values):
            params = s.apply(params, v)
        return params

    def _markers_spec(self, measured_markers):
        if measured_markers is None:
            return None
        if arm_params(self.base).markers:
            return True
        if self.marker_arc is None or self.marker_arc.size != len(measured_markers):
            raise ValueError(f'{len(measured_markers)} measured markers need their '
                             f'{len(measured_markers)} arc positions (marker_arc)')
        return self.marker_arc

    def _jacobian(self, tensions, directions, spec, nominal):
        """Central differences of the prediction by each parameter (one-sided at a bound)."""
        H = np.zeros((nominal.size, self.x.size))
        for i, (lo, hi) in enumerate(self.bounds):
            low, high = max(self.x[i] - self.steps[i], lo), min(self.x[i] + self.steps[i], hi)
            values = []
            for v in (low, high):
                if v == self.x[i]:
                    values.append(nominal)
                    continue
                x = self.x.copy()
                x[i] = v
                tip, points, _ = observe(self._apply(x), tensions, directions, spec, self._warm)
                values.append(_vector(tip, points))
            H[:, i] = (values[1] - values[0]) / (high - low)
        return H

    def _stale(self, predicted, directions):
        """Return True when the parameter Jacobian must be made anew (module docstring)."""
        if self._H is None or self._since >= self.relinearise_every or \
                self._H.shape[0] != predicted.size:
            return True
        before, flips = self._linearised
        if (directions is None) != (flips is None) or \
                (flips is not None and not np.array_equal(flips, directions)):
            return True
        return bool(np.max(np.abs(predicted - before)) > self.relinearise_m)

    def _tension_noise(self, tensions, directions, spec, nominal):
        """Return J_T sigma_T^2 J_T^T of the prediction (zeros when tension_sigma_n is 0)."""
        if not self.tension_sigma_n:
            return 0.0
        J = tension_jacobian(self._params, tensions, directions, spec, nominal, self._warm)
        return self.tension_sigma_n ** 2 * J @ J.T

    def _gate(self, m):
        if m not in self._gates:
            self._gates[m] = float(self._chi2.ppf(self.gate_probability, m))
        return self._gates[m]

    def _health(self, stamp, value, m):
        value = min(value, self._gate(m) / m)
        self._window.append((stamp, value))
        self._window_sum += value
        while self._window and self._window[0][0] < stamp - self.window_s:
            self._window_sum -= self._window.popleft()[1]
        ratio = self._window_mean()
        level = LEVELS[0] if ratio < self.warn_ratio or \
            len(self._window) < HEALTH_MIN_SAMPLES else \
            LEVELS[1] if ratio < self.error_ratio else LEVELS[2]
        if level != self._level or self._level_since is None:
            self._level, self._level_since = level, stamp
        return Health(level, ratio, float(stamp - self._level_since), len(self._window))

    def step(self, stamp, tensions, directions=None, measured_tip=None, measured_markers=None):
        """
        Take one tracker sample; return the ``Step``.

        ``tensions``: the measured tensions at the arm's stamp (params' tendon order; the
        node's latest, replay's interpolated); ``directions``: the tendon directions in
        force (friction sign); ``measured_tip`` (3,) and ``measured_markers`` (m, 3) in
        softarm_base. The prediction before the update is the one the caller served.
        """
        stamp = float(stamp)
        tip_m = np.asarray(measured_tip, dtype=float).reshape(3)
        spec = self._markers_spec(measured_markers)
        y = _vector(tip_m, None if measured_markers is None else
                    np.asarray(measured_markers, dtype=float))
        tip, points, result = observe(self._params, tensions, directions, spec, self._warm)
        if not result.ok:
            return self._skip(stamp, 'solver_failed', np.full(3, np.nan), np.nan)
        self._warm = result
        predicted = _vector(tip, points)
        if not np.all(np.isfinite(y)):
            return self._skip(stamp, 'not_finite', tip, np.nan)
        v = y - predicted
        R = np.diag(np.tile(self.sigma_m ** 2, y.size // 3))
        R = R + self._tension_noise(tensions, directions, spec, predicted)
        # Propagate the random walk over the time since the last propagation.
        P = self.P.copy()
        if self._last is not None:
            dt = max(stamp - self._last, 0.0)
            P[np.diag_indices_from(P)] += np.where(self.at_bound, 0.0, self.drift_rate ** 2) * dt
        if self._stale(predicted, directions):
            self._H = self._jacobian(tensions, directions, spec, predicted)
            self._since = 0
            self._linearised = (predicted, None if directions is None else
                                np.array(directions, dtype=float))
        self._since += 1
        H = self._H
        S = H @ P @ H.T + R
        d2 = float(v @ np.linalg.solve(S, v))
        health = self._health(stamp, float(v @ v) / float(np.trace(R)), y.size)
        if health.level == 'ERROR' and health.held_s > self.freeze_after_s and not self.frozen:
            self.frozen = True
            self.frozen_reason = (f'health ERROR for more than {self.freeze_after_s:g} s: the '
                                  f'tracked parameters do not explain the residual')
        if self.frozen or self.at_bound.all():
            return self._finish(stamp, tip, tip_m - tip, d2, 'frozen', health)
        if d2 > self._gate(y.size):
            return self._finish(stamp, tip, tip_m - tip, d2, 'gated', health)
        active = ~self.at_bound
        x = self.x.copy()
        if active.all():            # the common case: S as above (Joseph form below)
            K = np.linalg.solve(S, H @ P).T
            x += K @ v
            A = np.eye(x.size) - K @ H
            P = A @ P @ A.T + K @ R @ K.T
        else:                       # the frozen ones keep their variances, not the covariance
            Ha = H[:, active]
            Pa = P[np.ix_(active, active)]
            S = Ha @ Pa @ Ha.T + R
            K = np.linalg.solve(S, Ha @ Pa).T
            x[active] += K @ v
            A = np.eye(active.sum()) - K @ Ha
            P[np.ix_(active, active)] = A @ Pa @ A.T + K @ R @ K.T
            P[np.ix_(active, ~active)] = A @ P[np.ix_(active, ~active)]
            P[np.ix_(~active, active)] = P[np.ix_(active, ~active)].T
        for i, (lo, hi) in enumerate(self.bounds):
            if not self.at_bound[i] and not lo < x[i] < hi:
                x[i] = min(max(x[i], lo), hi)
                self.at_bound[i] = True
        self.x, self.P, self._last = x, P, stamp
        self._params = self._apply(x)
        return self._finish(stamp, tip, tip_m - tip, d2, 'updated', health)

    def _window_mean(self):
        return max(self._window_sum, 0.0) / len(self._window) if self._window else 0.0

    def _skip(self, stamp, reason, tip, d2):
        health = Health(self._level, self._window_mean(),
                        float(stamp - self._level_since) if self._level_since is not None
                        else 0.0, len(self._window))
        return self._finish(stamp, tip, np.full(3, np.nan), d2, reason, health)

    def _finish(self, stamp, tip, residual, d2, reason, health):
        self.counts[reason] += 1
        return Step(stamp, self.x.copy(), np.sqrt(np.diag(self.P)), np.asarray(tip, float),
                    residual, d2, reason == 'updated', reason, health, self.frozen,
                    tuple(bool(b) for b in self.at_bound))


def tension_jacobian(params, tensions, directions=None, markers=None, nominal=None,
                     initial=None):
    """Return d prediction / d tensions ((3 + 3 m), tendons) by central differences."""
    tensions = np.asarray(tensions, dtype=float)
    if nominal is None:
        tip, points, _ = observe(params, tensions, directions, markers, initial)
        nominal = _vector(tip, points)
    J = np.zeros((nominal.size, tensions.size))
    for j in range(tensions.size):
        low, high = tensions.copy(), tensions.copy()
        low[j] = max(tensions[j] - TENSION_STEP_N, 0.0)
        high[j] = tensions[j] + TENSION_STEP_N
        a = _vector(*observe(params, low, directions, markers, initial)[:2])
        b = _vector(*observe(params, high, directions, markers, initial)[:2])
        J[:, j] = (b - a) / (high[j] - low[j])
    return J


def tension_covariance(params, tensions, directions=None, tension_sigma_n=0.0, markers=None,
                       nominal=None, initial=None):
    """
    Return the mean-square error matrix of the prediction from the load cells' noise.

    E[(f(T + e) - f(T)) (f(T + e) - f(T))^T] for e ~ N(0, diag(sigma^2)), ``tension_sigma_n``
    [N] a number or one per tendon, to second order: f is fitted by a quadratic through
    f(T), f(T +- sigma_j e_j) and f(T + sigma_j e_j + sigma_k e_k) (1 + n (n + 3) / 2
    solves for n tendons with noise), and the Gaussian moments give
    J S J^T + (t t^T + 2 sum_jk A_jk A_jk^T) / 4, A_jk = H_jk sigma_j sigma_k, t = sum_j A_jj.
    The quadratic term matters where the first-order one is thin: a 3-tendon arm's axial
    direction near straight (the shortening is quadratic in the bending), where J S J^T alone
    is several times too small and a chi-square test of the served tip fails there. A slack
    tendon is sampled through the model's clipping at 0 N (the fit is then rough).
    """
    tensions = np.asarray(tensions, dtype=float)
    sigma = np.broadcast_to(np.asarray(tension_sigma_n, dtype=float), tensions.shape)
    if nominal is None:
        tip, points, _ = observe(params, tensions, directions, markers, initial)
        nominal = _vector(tip, points)
    nominal = np.asarray(nominal, dtype=float)
    noisy = [j for j in range(tensions.size) if sigma[j] > 0]
    if not noisy:
        return np.zeros((nominal.size, nominal.size))

    def at(shift):
        return _vector(*observe(params, tensions + shift, directions, markers, initial)[:2])

    first, second = {}, {}
    for j in noisy:
        e = np.zeros(tensions.size)
        e[j] = sigma[j]
        high, low = at(e), at(-e)
        first[j] = (high - low) / 2.0                       # J_j sigma_j
        second[j, j] = (high + low - 2.0 * nominal)         # H_jj sigma_j^2
    for a, j in enumerate(noisy):
        for k in noisy[a + 1:]:
            e = np.zeros(tensions.size)
            e[j], e[k] = sigma[j], sigma[k]
            # f(T + s_j + s_k) - f = J_j s_j + J_k s_k + (A_jj + A_kk) / 2 + A_jk
            second[j, k] = at(e) - nominal - first[j] - first[k] - \
                (second[j, j] + second[k, k]) / 2.0
    J = np.stack([first[j] for j in noisy], axis=1)
    trace = sum(second[j, j] for j in noisy)
    cov = J @ J.T + np.outer(trace, trace) / 4.0
    for (j, k), A in second.items():
        cov += (1.0 if j == k else 2.0) * np.outer(A, A) / 2.0
    return cov


def tip_covariance(params, tensions, directions=None, tension_sigma_n=0.0, names=(),
                   parameter_cov=None):
    """
    Return the 3x3 covariance of the predicted tip position [m^2].

    The load cells' noise (``tension_sigma_n`` [N], independent per tendon; a number or one
    per tendon) carried to the tip to second order (``tension_covariance``: J_T Sigma_T
    J_T^T plus the quadratic term), plus J_p Sigma_p J_p^T for the covariance
    ``parameter_cov`` (k, k) of the parameters ``names`` (the estimator's ``covariance``
    online, a calibration's intervals otherwise; linearised, so valid while the tip is close
    to linear over a few sigma of them). Both through the one prediction path (central
    differences). The two are independent: the parameters' error was made on other samples.
    Left out: model-form error (what no tracked parameter can express: an unmodelled
    effect, a wrong law), tracker noise (this is the covariance of the prediction, not of a
    measurement) and solver tolerance. Model-form error shows in the estimator's health
    instead: the residual against the noise floor.

    ``tension_sigma_n`` is the noise of the tensions the prediction is made from: a node
    serving the latest sample, the load cell's sigma; replay interpolating two samples,
    between 0.71 and 1 times it (sqrt(w^2 + (1 - w)^2)), so the sigma is conservative there.
    """
    tensions = np.asarray(tensions, dtype=float)
    tip, _, result = observe(params, tensions, directions)
    if not result.ok:
        return np.full((3, 3), np.nan)
    cov = tension_covariance(params, tensions, directions, tension_sigma_n, None, tip, result)
    if names:
        scalars = trackable(params, list(names))
        Sigma = np.asarray(parameter_cov, dtype=float)
        if Sigma.shape != (len(scalars), len(scalars)):
            raise ValueError(f'parameter_cov must be {len(scalars)}x{len(scalars)} for '
                             f'{", ".join(s.name for s in scalars)}, got shape {Sigma.shape}')
        Jp = np.zeros((3, len(scalars)))
        for i, s in enumerate(scalars):
            x = s.value(params)
            h = FD_FRACTION * (s.bounds[1] - s.bounds[0])
            low, high = max(x - h, s.bounds[0]), min(x + h, s.bounds[1])
            a = observe(s.apply(params, low), tensions, directions, None, result)[0]
            b = observe(s.apply(params, high), tensions, directions, None, result)[0]
            Jp[:, i] = (b - a) / (high - low)
        cov += Jp @ Sigma @ Jp.T
    return cov


def track_recording(estimator, recording, prediction=None, use_markers=True):
    """
    Run ``estimator`` over the tracker samples of ``recording``; return the ``OnlineRun``.

    ``prediction``: the open-loop ``analysis.recording.predict`` of the recording (made here
    when None); its tensions and directions at the arm's stamps feed the estimator, and
    only its valid samples (predicted, not screened out) are used. Markers are used when
    they share the tracker stamps and ``use_markers``.
    """
    if prediction is None:
        prediction = predict(estimator.base, recording)
    rows = np.flatnonzero(prediction.valid)
    markers = None
    if use_markers and recording.markers is not None and recording.markers.shape[0] and \
            np.array_equal(recording.marker_stamps, recording.tracker_stamps):
        markers = recording.markers[rows]
        if not arm_params(estimator.base).markers and estimator.marker_arc is None:
            estimator.marker_arc = marker_arc_positions(
                arm_params(estimator.base).length, recording.markers.shape[1],
                recording.metadata.get('marker_arc_positions'))
    return run_online(estimator, recording.tracker_stamps[rows], prediction.tensions[rows],
                      prediction.directions[rows], recording.tip[rows], markers)


def run_online(estimator, stamps, tensions, directions, tip, markers=None):
    """
    Run ``estimator`` over samples (in stamp order); return the ``OnlineRun``.

    ``tensions``/``directions`` (n, tendons) at the arm's stamps, ``tip`` (n, 3), ``markers``
    None or (n, m, 3).
    """
    started = time.process_time()
    steps = [estimator.step(t, tensions[i], directions[i], tip[i],
                            None if markers is None else markers[i])
             for i, t in enumerate(stamps)]
    cpu = time.process_time() - started
    return online_run(estimator, estimator.names, steps, cpu)


def online_run(estimator, names, steps, cpu_s=0.0):
    """Return the ``OnlineRun`` of ``estimator``'s ``steps`` for ``names`` (stamp order)."""
    k = len(names)

    def column(get, width):
        return np.array([get(s) for s in steps], dtype=float).reshape(len(steps), width)

    return OnlineRun(
        names=names, stamps=np.array([s.stamp for s in steps], dtype=float),
        estimates=column(lambda s: s.estimate, k), sigmas=column(lambda s: s.sigma, k),
        predicted=column(lambda s: s.predicted, 3), residual=column(lambda s: s.residual, 3),
        accepted=np.array([s.accepted for s in steps], bool),
        level=np.array([LEVELS.index(s.health.level) for s in steps], int),
        ratio=np.array([s.health.ratio for s in steps]), counts=dict(estimator.counts),
        final=estimator.estimates(), frozen=estimator.frozen,
        at_bound=tuple(bool(b) for b in estimator.at_bound), cpu_s=cpu_s)
