"""Discovery stage 2a: predictions at the analysed samples, held-out blocks, box least squares."""
import numpy as np
from scipy import optimize

from softarm_model.analysis.recording import predict
from softarm_model.model.effects import solve_inputs


class Predictor:
    """
    Predictions at the analysed tracker samples, counted and warm-started.

    Each ``key`` keeps its last solve, the next one's warm start; a prediction that differs
    from it in the tracker registration alone (``effects.solve_inputs``) reuses it.
    """

    def __init__(self, recording, index):
        self.recording = recording
        self.stamps = recording.tracker_stamps[index]
        self.measured = recording.tip[index]
        self.phi = recording.tip_phi[index]
        self.size = self.stamps.size
        self.evaluations = 0
        self.length = None
        self._warm = {}

    def run(self, params, rows=None, key=None, like=None):
        """
        Return (residual (m, 3), phi residual (m,), Prediction) at ``rows``.

        ``like``: start from the last solve on all samples (a fold's refit, a Jacobian's
        step are near the full fit) rather than from this key's.
        """
        stamps = self.stamps if rows is None else self.stamps[rows]
        key = 'all' if rows is None else key
        inputs = solve_inputs(params)
        inputs_last, initial = self._warm.get(key, (None, None))
        # (A one-sample batch is not warm-started: solve's single path expects a scalar.)
        if initial is not None and (len(initial) != stamps.size or stamps.size == 1):
            initial = None
        solved = initial if initial is not None and inputs_last == inputs else None
        full = self._warm.get('all', (None, None))[1]
        if like and solved is None and full is not None and len(full) == self.size and \
                stamps.size > 1:
            initial = full.warm_start(rows)
        prediction = predict(params, self.recording, stamps=stamps, initial=initial,
                             lag_free=True, solved=solved)
        self.evaluations += 1
        if key is not None and prediction.result is not None and \
                len(prediction.result) == stamps.size:
            self._warm[key] = (inputs, prediction.result)
        measured = self.measured if rows is None else self.measured[rows]
        phi = self.phi if rows is None else self.phi[rows]
        dphi = np.angle(np.exp(1j * (phi - prediction.phi)))
        return measured - prediction.sensor, dphi, prediction

    def residual(self, params, rows=None, key=None, like=None):
        """Return only the position part, shape (m, 3), of ``run``."""
        return self.run(params, rows, key, like)[0]


def with_effects(params, effects, values):
    """Return ``params`` with each scalar effect of ``effects`` set to its value."""
    for effect, value in zip(effects, values):
        params = effect.apply(params, value)
    return params


def box_lstsq(jac, resid, lower, upper):
    """Minimise |resid - jac @ delta|^2 over delta in [lower, upper] (few unknowns)."""
    a = jac.T @ jac
    b = jac.T @ resid
    k = a.shape[0]
    scale = np.sqrt(np.maximum(np.diag(a), 1e-300))
    a_s = a / np.outer(scale, scale) + 1e-12 * np.eye(k)
    try:
        chol = np.linalg.cholesky(a_s)
    except np.linalg.LinAlgError:
        return np.zeros(k)
    rhs = np.linalg.solve(chol, b / scale)
    sol = optimize.lsq_linear(chol.T, rhs, bounds=(lower * scale, upper * scale))
    return sol.x / scale


def blocks(samples, count):
    """Split the samples into ``count`` contiguous blocks at hold/ramp unit boundaries."""
    units = samples.unit
    n = units.size
    starts = np.flatnonzero(np.concatenate([[True], units[1:] != units[:-1]]))
    if starts.size < count:
        edges = np.linspace(0, n, count + 1).round().astype(int)
    else:
        targets = np.linspace(0, n, count + 1)[1:-1]
        cut = np.unique(starts[np.argmin(np.abs(starts[None, :] - targets[:, None]), 1)])
        edges = np.concatenate([[0], cut[cut > 0], [n]])
    label = np.zeros(n, int)
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        label[a:b] = k
    return label
