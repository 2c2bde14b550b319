"""
Discovery: find where the model is wrong, trace it to a catalog effect, add it, re-score.

Arrays in, a report dict and updated params out (no ROS, no files). Every prediction goes
through ``analysis.recording.predict``, on the recording with its tensions denoised
(``denoised_tensions``: errors in variables). The steps (docs/discover.md):

1. Baseline residual at every tracker stamp; noise floor from static holds
   (``residuals.noise_floor``); structure tests (``residuals.diagnose``).
2. Each effect of ``model.effects.EFFECTS`` is one bounded scalar. It is fitted on the whole
   recording (grid, then bounded Brent on a decimated set, then a Gauss-Newton polish on all
   samples) and, for scoring, refitted without each of K contiguous time blocks (the fold
   fits are Gauss-Newton steps from the full fit) and predicted on the block it did not see.
3. A candidate is claimed only if its held-out improvement is material (it removes at least
   ``CLAIM_M`` of systematic RMS and ``CLAIM_EXCESS_FRACTION`` of the reference's excess over
   the noise floor, credited at most up to that excess), consistent (most folds improve; the
   paired per-hold gain is positive beyond noise) and a BIC with an autocorrelation-corrected
   sample size agrees. A second effect must pass the same test against the model it
   extends; ambiguous near-equals of a stage's best are extended too (a small beam).
4. The selected effects get 95 % intervals from a delete-a-group jackknife over contiguous
   holds and ramps (autocorrelated residuals make a Hessian interval far too narrow).
5. The verdict ``explained`` holds only if the held-out residual of the final model is
   within a material margin of the noise floor and no structure test still fires.
"""
import dataclasses
from dataclasses import dataclass
import math
import time

import numpy as np
from scipy import optimize, stats

from softarm_model.analysis import replay, residuals as res, robust
from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import predict, register
from softarm_model.model import ArmParams, EFFECTS

# Claim rule (see the module docstring and docs/discover.md for how these were chosen).
CLAIM_M = 0.25e-3               # systematic RMS a claimed effect must remove [m]
CLAIM_FLOOR_FRACTION = 0.25     # ... or this fraction of the noise floor, if larger
CLAIM_EXCESS_FRACTION = 0.10    # ... and this share of the reference's excess MSE
CLAIM_FOLD_FRACTION = 0.75      # share of held-out folds that must improve
CLAIM_Z = 1.5                   # paired per-hold z: the gain is not one hold's
AMBIGUOUS_Z = 2.0               # the best is not significantly better than the runner-up
UNIDENTIFIABLE_M = 2e-5         # predictions move less than this over the bounds [m]
CONFOUNDED_COS = 0.95           # two effects move the predictions (almost) alike
EXPLAINED_M = 0.25e-3           # excess over the floor still called noise [m]
EXPLAINED_FLOOR_FRACTION = 0.3  # ... or this fraction of the floor, if larger
FIT_SAMPLES = 2000              # samples for the coarse fit (decimated evenly)
GRID_POINTS = 9
STEP_FRACTION = 0.01            # finite-difference step, share of the bounds
JACKKNIFE_GROUPS = 20
BEAM = 3                        # models a stage extends: the best and its near-equals
FAILED_PENALTY_M = 0.15         # residual charged for a sample whose solve fails [m]
DENOISE_STEADY_S = 10.0         # running mean over steady tension stretches [s]
DENOISE_DETECT_S = 0.5          # a stretch is steady when it stays in its noise band this long
DENOISE_RAMP_S = 0.05           # ... and over everything else [s]
BIN_S = 0.1                     # fits use residuals averaged over bins this long [s]
NEAR_BOUND_FRACTION = 0.05      # an estimate this close to a search bound is reported so


@dataclass(frozen=True)
class Discovery:
    """Outcome of ``discover``: the report, the updated params and arrays for plots."""

    report: dict
    params: ArmParams            # the input params with the selected effects on
    stamps: np.ndarray           # analysed tracker stamps (n,)
    measured: np.ndarray         # (n, 3) tracker positions
    baseline: np.ndarray         # (n, 3) baseline predictions
    after: np.ndarray            # (n, 3) predictions with the selected effects
    samples: res.Samples


def denoised_tensions(stamps, tensions, steady_s=DENOISE_STEADY_S, ramp_s=DENOISE_RAMP_S,
                      detect_s=DENOISE_DETECT_S):
    """
    Tensions denoised for the analysis (errors in variables); returns (tensions, info).

    Noisy measured tensions bias a fit in two ways: clipping a slack tendon's reading at
    zero adds E[max(e, 0)] = sigma / sqrt(2 pi) of phantom tension to every prediction (it
    would be fitted as a small base tilt or payload), and interpolating between noisy
    samples halves the prediction noise half-way between samples, which pulls a fitted
    time offset toward half a sample period. Each tendon gets a centred running mean over
    ``ramp_s`` everywhere and over up to ``steady_s`` where it stays within its noise band
    over ``detect_s``; the window never reaches past a steady stretch. Centred means keep
    linear ramps and drifts unbiased; corners are rounded symmetrically, which cancels
    between a ramp's two ends.
    """
    tensions = np.asarray(tensions, dtype=float)
    n = stamps.size
    out = tensions.copy()
    info = {'ramp_window_s': ramp_s, 'steady_window_s': steady_s, 'steady_detect_s': detect_s,
            'steady_fraction': [], 'noise_n': []}
    if n < 8:
        return out, info
    dt = float(np.median(np.diff(stamps)))
    half = max(1, int(round(detect_s / 2 / dt)))
    wide = max(1, int(round(steady_s / 2 / dt)))
    short = max(1, int(round(ramp_s / 2 / dt)))
    idx = np.arange(n)
    for j in range(tensions.shape[1]):
        x = tensions[:, j]
        noise = 1.4826 * np.median(np.abs(np.diff(x))) / np.sqrt(2)
        csum = np.concatenate([[0.0], np.cumsum(x)])

        def running(first, stop, radius_max):
            i = idx[first:stop]
            radius = np.minimum(np.minimum(i - first, stop - 1 - i), radius_max)
            return (csum[i + radius + 1] - csum[i - radius]) / (2 * radius + 1)

        smooth = running(0, n, short)
        padded = np.pad(smooth, half, mode='edge')
        view = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
        steady = (view.max(axis=1) - view.min(axis=1)) < \
            0.02 + 6.0 * noise / np.sqrt(2 * short + 1)
        out[:, j] = smooth
        edges = np.flatnonzero(np.diff(np.concatenate([[0], steady.view(np.int8), [0]])))
        for first, stop in zip(edges[::2], edges[1::2]):
            out[first:stop, j] = running(first, stop, wide)
        info['steady_fraction'].append(float(np.mean(steady)))
        info['noise_n'].append(float(noise))
    return out, info


class _Predictor:
    """Predictions at the analysed tracker samples, counted and warm-started."""

    def __init__(self, recording, index):
        self.recording = recording
        self.stamps = recording.tracker_stamps[index]
        self.measured = recording.tip[index]
        self.phi = recording.tip_phi[index]
        self.size = self.stamps.size
        self.evaluations = 0
        self.length = None
        self._warm = {}

    def run(self, params, rows=None, key=None):
        """Return (residual (m, 3), phi residual (m,), Prediction) at ``rows``."""
        stamps = self.stamps if rows is None else self.stamps[rows]
        key = 'all' if rows is None else key
        initial = self._warm.get(key)
        # (A one-sample batch is not warm-started: solve's single path expects a scalar.)
        if initial is not None and (len(initial) != stamps.size or stamps.size == 1):
            initial = None
        prediction = predict(params, self.recording, stamps=stamps, initial=initial,
                             lag_free=True)
        self.evaluations += 1
        if key is not None and prediction.result is not None and \
                len(prediction.result) == stamps.size:
            self._warm[key] = prediction.result
        measured = self.measured if rows is None else self.measured[rows]
        phi = self.phi if rows is None else self.phi[rows]
        dphi = np.angle(np.exp(1j * (phi - prediction.phi)))
        return measured - prediction.sensor, dphi, prediction

    def residual(self, params, rows=None, key=None):
        """Return only the position part, shape (m, 3), of ``run``."""
        return self.run(params, rows, key)[0]


def _sse(residual):
    """Sum of squared in-plane residuals; failed solves are charged a large residual."""
    xy = residual[:, :2]
    bad = ~np.isfinite(xy).all(axis=1)
    return float(np.sum(xy[~bad] ** 2) + np.count_nonzero(bad) * FAILED_PENALTY_M ** 2)


def _mse3(residual):
    """Mean squared 3-D residual over the finite samples."""
    sq = np.sum(residual ** 2, axis=1)
    return float(np.mean(sq[np.isfinite(sq)])) if np.isfinite(sq).any() else math.nan


def _with(params, effects, values):
    for effect, value in zip(effects, values):
        params = effect.apply(params, value)
    return params


def _box_lstsq(jac, resid, lower, upper):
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


def _blocks(samples, count):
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


class _Fit:
    """One model (a list of effects) fitted on the full recording and scored by blocks."""

    def __init__(self, effects, values, resid, phi, jac, heldout, fold_values, ci, se,
                 sensitivity, at_bound, binned_resid=None):
        self.effects = effects
        self.values = values
        self.resid = resid
        self.phi = phi
        self.jac = jac
        self.heldout = heldout
        self.fold_values = fold_values
        self.ci = ci
        self.se = se
        self.sensitivity = sensitivity
        self.at_bound = at_bound
        self.binned_resid = binned_resid

    @property
    def names(self):
        """Return the effect names, each multi-parameter effect once."""
        return list(dict.fromkeys(e.name for e in self.effects))


class _Discoverer:
    """
    State shared by the steps of one discovery run.

    Every prediction of the analysis sees the recording with its tensions denoised
    (``denoised_tensions``, errors in variables); fits also average residuals over short
    bins. ``raw`` predicts from the tensions as recorded, for the figures ``softarm replay``
    would give.
    """

    def __init__(self, recording, params, tracker_noise):
        self.recording = recording
        self.params = params
        self.tracker_noise = tracker_noise
        denoised, self.denoise_info = denoised_tensions(recording.tension_stamps,
                                                        recording.tensions)
        self.denoised = dataclasses.replace(recording, tensions=denoised)
        self.set_index(self._analysed_index(recording, params))

    def set_index(self, index):
        """Analyse the tracker samples ``index``."""
        self.index = index
        self.model = _Predictor(self.denoised, index)
        self.raw = _Predictor(self.recording, index)

    @property
    def evaluations(self):
        """Return the number of batch predictions made."""
        return self.model.evaluations + self.raw.evaluations

    @staticmethod
    def _analysed_index(recording, params):
        """
        Return the tracker samples to analyse.

        Those with a finite pose whose tension time stays covered for any clock effect
        inside its bounds.
        """
        ts = recording.tension_stamps
        if ts.size < 2:
            raise ValueError('the recording has fewer than two tension samples')
        shift = max([abs(params.time_offset)] +
                    [max(abs(b) for b in e.bounds) for e in EFFECTS.values()
                     if e.kind == 'clock'])
        stamps = recording.tracker_stamps
        ok = np.isfinite(recording.tip).all(axis=1) & \
            (stamps - shift >= ts[0]) & (stamps + shift <= ts[-1])
        if not ok.any():
            # Short static recordings (one pose per trial): use what the tensions cover.
            ok = np.isfinite(recording.tip).all(axis=1) & (stamps >= ts[0]) & \
                (stamps <= ts[-1])
        return np.flatnonzero(ok)

    def prepare(self, samples, folds):
        """Fix the time blocks, the jackknife groups, the fit bins and the coarse-fit rows."""
        self.samples = samples
        n_units = int(samples.unit.max() + 1) if samples.size else 0
        k_folds = n_units if 3 <= n_units <= 2 * folds else folds
        self.blocks = _blocks(samples, k_folds)
        self.groups = _blocks(samples, min(JACKKNIFE_GROUPS, max(n_units, 3)))
        stride = max(1, math.ceil(samples.size / FIT_SAMPLES))
        self.fit_rows = np.arange(0, samples.size, stride)
        # Bins never straddle a hold/ramp unit, so every bin lies in one block and one group.
        start = samples.stamps[0] if samples.size else 0.0
        window = np.floor((samples.stamps - start) / BIN_S).astype(int)
        new = np.concatenate([[True], (window[1:] != window[:-1]) |
                              (samples.segment[1:] != samples.segment[:-1])])
        self.bins = np.cumsum(new) - 1
        self.bin_count = np.bincount(self.bins).astype(float)
        first = np.flatnonzero(new)
        self.bin_block, self.bin_group = self.blocks[first], self.groups[first]

    def binned(self, values):
        """Bin means times sqrt(count): least squares on these weighs each sample once."""
        values = np.nan_to_num(np.asarray(values, dtype=float))
        flat = values.reshape(values.shape[0], -1)
        sums = np.stack([np.bincount(self.bins, flat[:, c], minlength=self.bin_count.size)
                         for c in range(flat.shape[1])], axis=-1)
        out = sums / np.sqrt(self.bin_count)[:, None]
        return out.reshape((self.bin_count.size,) + values.shape[1:])

    # -- fitting -------------------------------------------------------------------------
    def jacobian(self, effects, values):
        """Differentiate the prediction by each effect value: (n, 2, k), central differences."""
        jac = np.empty((self.model.size, 2, len(effects)))
        for j, effect in enumerate(effects):
            lo, hi = effect.bounds
            h = STEP_FRACTION * (hi - lo)
            up, down = min(values[j] + h, hi), max(values[j] - h, lo)
            v_up, v_down = list(values), list(values)
            v_up[j], v_down[j] = up, down
            r_up = self.model.residual(_with(self.params, effects, v_up), None, 'jac')
            r_dn = self.model.residual(_with(self.params, effects, v_down), None, 'jac')
            jac[:, :, j] = -(r_up - r_dn)[:, :2] / (up - down)
        return np.nan_to_num(jac)

    def scalar_fit(self, base, effect):
        """Grid then bounded Brent on the coarse-fit rows: (value, sensitivity [m])."""
        rows = self.fit_rows
        lo, hi = effect.bounds
        grid = np.unique(np.clip(np.concatenate([np.linspace(lo, hi, GRID_POINTS),
                                                 [effect.null, effect.value(base)]]), lo, hi))
        residuals = [self.model.residual(effect.apply(base, g), rows, 'fit') for g in grid]
        sse = np.array([_sse(r) for r in residuals])
        # Sensitivity near the current value: how far the predictions move between the grid
        # points either side of it (a clock shift inside long static holds moves nothing,
        # even if a large shift would reach the ramps between them).
        at = int(np.argmin(np.abs(grid - effect.value(base))))
        near = residuals[min(at + 1, grid.size - 1)] - residuals[max(at - 1, 0)]
        moved = np.linalg.norm(near[:, :2], axis=1)
        sensitivity = float(np.nanmax(moved)) if np.isfinite(moved).any() else 0.0
        best = int(np.argmin(sse))
        if sensitivity < UNIDENTIFIABLE_M:
            return effect.value(base), sensitivity
        a, b = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
        found = optimize.minimize_scalar(
            lambda v: _sse(self.model.residual(effect.apply(base, v), rows, 'fit')),
            bounds=(a, b), method='bounded', options={'xatol': 2e-3 * (hi - lo)})
        value = found.x if found.fun <= sse[best] else grid[best]
        return float(value), sensitivity

    def multi_start(self, base, effect):
        """
        Start a multi-parameter effect at its current values: (values, sensitivity [m]).

        The Gauss-Newton polish of ``fit`` takes it from there (such effects are close to
        linear near null); the sensitivity is the least any one parameter moves the
        predictions over one grid step either side.
        """
        rows = self.fit_rows
        values = list(effect.value(base))
        moved = []
        for j, part in enumerate(effect.components):
            lo, hi = part.bounds
            step = (hi - lo) / (GRID_POINTS - 1)
            up, down = list(values), list(values)
            up[j], down[j] = min(values[j] + step, hi), max(values[j] - step, lo)
            r_up = self.model.residual(effect.apply(base, up), rows, 'fit')
            r_dn = self.model.residual(effect.apply(base, down), rows, 'fit')
            norm = np.linalg.norm((r_up - r_dn)[:, :2], axis=1)
            moved.append(float(np.nanmax(norm)) if np.isfinite(norm).any() else 0.0)
        return values, min(moved)

    def fit(self, effects, start, sensitivity):
        """
        Fit ``effects`` from ``start`` and score them.

        A Gauss-Newton polish on all (binned) samples, then the fold fits, the held-out
        predictions and the block jackknife.
        """
        lower = np.array([e.bounds[0] for e in effects])
        upper = np.array([e.bounds[1] for e in effects])
        values = np.clip(np.array(start, dtype=float), lower, upper)
        k = len(effects)
        full, phi, _ = self.model.run(_with(self.params, effects, values))
        resid = self.binned(full[:, :2])
        sse = float(np.sum(resid ** 2))
        jac = None
        for _ in range(2 if k > 1 else 1):
            jac = self.binned(self.jacobian(effects, values))
            step = _box_lstsq(jac.reshape(-1, k), resid.reshape(-1), lower - values,
                              upper - values)
            trial = np.clip(values + step, lower, upper)
            full_t, phi_t, _ = self.model.run(_with(self.params, effects, trial))
            r_t = self.binned(full_t[:, :2])
            sse_t = float(np.sum(r_t ** 2))
            if sse_t >= sse:
                break
            gain, values, resid, sse = sse - sse_t, trial, r_t, sse_t
            full, phi = full_t, phi_t
            if gain < 1e-6 * sse:
                break

        def refit(keep):
            return np.clip(values + _box_lstsq(jac[keep].reshape(-1, k),
                                               resid[keep].reshape(-1),
                                               lower - values, upper - values), lower, upper)

        heldout = np.full((self.model.size, 3), np.nan)
        fold_values = []
        for b in range(self.blocks.max() + 1):
            rows = np.flatnonzero(self.blocks == b)
            fold = refit(self.bin_block != b)
            fold_values.append(fold)
            heldout[rows] = self.model.residual(_with(self.params, effects, fold), rows,
                                                f'fold{b}')
        ci, se = self.jackknife(effects, values, full, jac, resid, one_sided=False)
        # At a bound of its plausible range (other than the neutral value): the effect is
        # probably standing in for something else, and the interval means little.
        at_bound = [_bound_state(v, lo, hi, e.null)
                    for v, lo, hi, e in zip(values, lower, upper, effects)]
        return _Fit(effects, values, full, phi, jac, heldout, np.array(fold_values), ci, se,
                    sensitivity, at_bound, binned_resid=resid)

    def final_intervals(self, fit):
        """Recompute the selected model's intervals with one-sided derivatives."""
        fit.ci, fit.se = self.jackknife(fit.effects, fit.values, fit.resid, fit.jac,
                                        fit.binned_resid, one_sided=True)

    def jackknife(self, effects, values, full, jac, resid, one_sided):
        """
        Return the 95 % interval and standard error from a delete-a-group jackknife.

        Groups are contiguous runs of holds and ramps, so autocorrelated residuals stay
        together. Each group's refit is linearised; ``one_sided`` uses the one-sided
        derivative on the side the refit moves to: where the model has a kink (a slack
        tendon clipped at zero), one side is flatter and the interval is asymmetric, as the
        estimate's spread is (two more predictions per effect).
        """
        k = len(effects)
        g = self.groups.max() + 1
        if g < 3:
            return np.full((k, 2), np.nan), np.full(k, np.nan)
        lower = np.array([e.bounds[0] for e in effects]) - values
        upper = np.array([e.bounds[1] for e in effects]) - values
        sides = [jac, jac]
        for sign in ((1.0, -1.0) if one_sided else ()):
            side = jac.copy()
            for j, effect in enumerate(effects):
                lo, hi = effect.bounds
                moved = np.clip(values[j] + sign * STEP_FRACTION * (hi - lo), lo, hi)
                if moved == values[j]:
                    continue
                shifted = values.copy()
                shifted[j] = moved
                r = self.model.residual(_with(self.params, effects, shifted), None, 'jac')
                side[..., j] = -(self.binned(r[:, :2]) - self.binned(full[:, :2])) / \
                    (moved - values[j])
            sides[0 if sign > 0 else 1] = side
        deltas = []
        for group in range(g):
            keep = self.bin_group != group
            r = resid[keep].reshape(-1)
            delta = _box_lstsq(jac[keep].reshape(-1, k), r, lower, upper)
            if one_sided:
                chosen = np.where(delta >= 0, 0, 1)
                side = np.stack([sides[c][keep][..., j] for j, c in enumerate(chosen)], -1)
                delta = _box_lstsq(side.reshape(-1, k), r, lower, upper)
            deltas.append(delta)
        deltas = np.array(deltas)
        centred = deltas - deltas.mean(axis=0)
        scale = (g - 1) / g
        se = np.sqrt(scale * np.sum(centred ** 2, axis=0))
        below = np.sqrt(2 * scale * np.sum(np.where(centred < 0, centred, 0) ** 2, axis=0))
        above = np.sqrt(2 * scale * np.sum(np.where(centred > 0, centred, 0) ** 2, axis=0))
        t = stats.t.ppf(0.975, g - 1)
        return np.stack([values - t * below, values + t * above], axis=-1), se


def _bound_state(value, lo, hi, null):
    """Return 'at' / 'near' a search bound (other than the neutral value), else None."""
    gap = min(value - lo, hi - value)
    if abs(value - null) <= 1e-3 * (hi - lo):
        return None
    if gap <= 1e-3 * (hi - lo):
        return 'at'
    return 'near' if gap <= NEAR_BOUND_FRACTION * (hi - lo) else None


def _compare(ref_heldout, ref_resid, fit_heldout, fit_resid, samples, blocks, floor_m,
             n_new=1):
    """Evidence that a model beats a reference on held-out data, and the claim rule."""
    sq_ref = np.sum(ref_heldout ** 2, axis=1)
    sq_fit = np.sum(fit_heldout ** 2, axis=1)
    ok = np.isfinite(sq_ref) & np.isfinite(sq_fit)
    diff = np.where(ok, sq_ref - sq_fit, 0.0)
    mse_ref, mse_fit = float(np.mean(sq_ref[ok])), float(np.mean(sq_fit[ok]))
    gain = mse_ref - mse_fit
    k = blocks.max() + 1
    fold_gain = np.array([np.mean(diff[(blocks == j) & ok]) if np.any((blocks == j) & ok)
                          else 0.0 for j in range(k)])
    improved = int(np.count_nonzero(fold_gain > 0))
    mean, se = res._cluster_mean(diff[ok], samples.unit[ok])
    z = float(mean / se) if np.isfinite(se) and se > 0 else (math.inf if mean > 0 else 0.0)
    # BIC with an effective sample size: autocorrelation shrinks the information.
    fraction = res._autocorrelation(ref_resid, samples)['effective_fraction'] \
        if samples.size > 12 else 1.0
    n_eff = max(2.0 * np.count_nonzero(ok) * fraction, 2.0)
    sse_ref, sse_fit = _sse(ref_resid), _sse(fit_resid)
    delta_bic = float(n_eff * math.log(max(sse_fit, 1e-300) / max(sse_ref, 1e-300)) +
                      n_new * math.log(n_eff))
    floor2 = (floor_m or 0.0) ** 2
    excess = max(mse_ref - floor2, 0.0)
    needed = max(max(CLAIM_M, CLAIM_FLOOR_FRACTION * (floor_m or 0.0)) ** 2,
                 CLAIM_EXCESS_FRACTION * excess)
    need_folds = math.ceil(CLAIM_FOLD_FRACTION * k)
    # Only systematic error can be removed: a gain beyond the reference's excess over the
    # noise floor is noise reduction (e.g. interpolating between noisy tension samples),
    # not physics, and earns no credit.
    credited = min(gain, excess) if floor_m is not None else gain
    checks = {'material': bool(credited >= needed), 'folds': bool(improved >= need_folds),
              'paired': bool(z >= CLAIM_Z), 'bic': bool(delta_bic < 0)}
    return {'heldout_mse_ref': mse_ref, 'heldout_mse': mse_fit, 'gain_m2': gain,
            'removed_rms_m': math.sqrt(max(gain, 0.0)),
            'credited_rms_m': math.sqrt(max(credited, 0.0)),
            'excess_rms_m': math.sqrt(excess),
            'needed_rms_m': math.sqrt(needed),
            'score': gain / excess if excess > 0 else (0.0 if gain <= 0 else math.inf),
            'folds_improved': improved, 'folds': int(k), 'folds_needed': need_folds,
            'paired_z': z, 'delta_bic': delta_bic, 'effective_samples': n_eff,
            'checks': checks, 'claimable': all(checks.values())}


def _rmse(mse):
    return math.sqrt(mse) if mse is not None and math.isfinite(mse) else None


def discover(recording, params=None, *, folds=5, max_effects=2, tracker_noise=None,
             effects=None):
    """
    Find the catalog effects a recording needs; return a ``Discovery``.

    ``params``: the model to test (default: paper values). ``folds``: time blocks for
    held-out scoring (recordings with few holds use leave-one-hold-out). ``max_effects``:
    how many effects may be claimed. ``tracker_noise``: per-axis tracker sigma [m] used only
    when the data hold no replicate samples to estimate the noise from. ``effects``: names
    to consider (default: the whole catalog, ``EFFECTS``).
    """
    started = time.perf_counter()
    params = params or ArmParams()
    unknown = [name for name in (effects or ()) if name not in EFFECTS]
    if unknown:
        raise ValueError(f'unknown effects {unknown}; the catalog is {list(EFFECTS)}')
    catalog = [EFFECTS[name] for name in (effects or EFFECTS)]
    if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
        raise ValueError(f'folds must be an integer >= 2, got {folds!r}')
    if isinstance(max_effects, bool) or not isinstance(max_effects, int) or max_effects < 0:
        raise ValueError(f'max_effects must be an integer >= 0, got {max_effects!r}')
    job = _Discoverer(recording, params, tracker_noise)

    # 1. Baseline and the samples' context; tracker faults out (analysis.robust).
    base_resid, base_phi, base_pred = job.model.run(params)
    screen = robust.screen(job.model.stamps, job.model.measured, job.model.phi, base_resid)
    valid = np.isfinite(base_resid).all(axis=1)
    dropped = int(np.count_nonzero(~valid & screen.keep))
    if not np.all(valid & screen.keep):
        job.set_index(job.index[valid & screen.keep])
        base_resid, base_phi, base_pred = job.model.run(params)
    if job.model.size < 3:
        raise ValueError(f'the recording has {job.model.size} usable tracker poses inside '
                         'the tension coverage; discovery needs at least 3')
    position = np.full(recording.tracker_stamps.size, -1)
    position[job.index] = np.arange(job.index.size)
    hold_index = [position[h.tracker_index] for h in find_holds(recording)]
    hold_index = [h[h >= 0] for h in hold_index if np.any(h >= 0)]
    samples = res.describe_samples(job.model.stamps, base_pred.tensions,
                                   base_pred.directions, base_pred.phi, base_pred.sensor,
                                   hold_index)
    phi_measured = _orientation_measured(recording.tip_phi[job.index])
    base_phi = base_phi if phi_measured else None
    noise = res.noise_floor(base_resid, samples, base_phi, assumed_m=tracker_noise)
    floor = noise['floor_m']
    job.prepare(samples, folds)

    # 2-4. Candidates, one effect at a time, each stage against the model it extends. When
    # the best of a stage is ambiguous, the next stage also extends its near-equals.
    stages, parents, final_entry = [], [None], None
    for stage in range(max(max_effects, 1)):
        entries, seen = [], set()
        for parent in parents:
            current = parent['fit'] if parent else None
            base = _with(params, current.effects, current.values) if current else params
            ref_heldout = current.heldout if current else base_resid
            ref_resid = current.resid if current else base_resid
            for effect in catalog:
                model = (current.effects if current else []) + list(effect.components)
                key = frozenset(e.name for e in model)
                if (current and effect.name in current.names) or key in seen:
                    continue
                seen.add(key)
                if len(effect.components) == 1:
                    value, sensitivity = job.scalar_fit(base, effect)
                    value = [value]
                else:
                    value, sensitivity = job.multi_start(base, effect)
                entry = {'name': effect.name, 'effect': effect, 'parent': parent,
                         'sensitivity_m': sensitivity}
                if sensitivity < UNIDENTIFIABLE_M:
                    entry.update(identifiable=False, fit=None, evidence=None)
                    entries.append(entry)
                    continue
                start = list(current.values if current else []) + list(value)
                fit = job.fit(model, start, sensitivity)
                entry.update(identifiable=True, fit=fit,
                             evidence=_compare(ref_heldout, ref_resid, fit.heldout, fit.resid,
                                               samples, job.blocks, floor))
                entries.append(entry)
        stages.append(entries)
        claimable = [e for e in entries if e['evidence'] and e['evidence']['claimable']]
        if not claimable or not max_effects:
            break
        best = min(claimable, key=lambda e: e['evidence']['heldout_mse'])
        best['ambiguous_with'] = _ambiguous(best, claimable, samples, floor)
        final_entry = best
        if len(best['fit'].names) >= max_effects:
            break
        # A further effect is credited with at most the excess that is left; if that is
        # below the claim threshold already, no candidate can pass.
        if floor is not None and _mse3(best['fit'].heldout) - floor ** 2 < \
                max(CLAIM_M, CLAIM_FLOOR_FRACTION * floor) ** 2:
            break
        alike = [a['entry'] for a in best['ambiguous_with']]
        parents = [best] + alike[:BEAM - 1]
    entry = final_entry
    while entry is not None:
        entry['selected'] = True
        entry = entry['parent']
    chosen = [final_entry['fit']] if final_entry else []
    if final_entry:
        job.final_intervals(final_entry['fit'])
    _attach_confounding(stages[0])

    # 5. The final model, replayed on all samples.
    final = chosen[-1] if chosen else None
    updated = _with(params, final.effects, final.values) if final else params
    after_resid = final.resid if final else base_resid
    after_phi = (final.phi if final else base_phi) if phi_measured else None
    after_heldout = final.heldout if final else base_resid

    # 6. Verdict.
    base_diag = res.diagnose(base_resid, samples, noise, base_phi)
    after_diag = res.diagnose(after_resid, samples, noise, after_phi)
    verdict = _verdict(after_heldout, noise, after_diag)
    if final is not None and not verdict['explained']:
        # Misattribution guard: what was added may be mimicking what the catalog lacks.
        firing = [name for name in verdict['where'] if name != 'level']
        verdict['stand_in'] = {
            'effects': final.names, 'structure_tests_firing': firing,
            'note': f'the selected effects ({", ".join(final.names)}) may be standing in for '
                    'structure the catalog does not explain; structure tests still firing: '
                    f'{", ".join(firing) or "none (only the level is above the floor)"}'}
    report = _report(recording, params, updated, samples, noise, base_resid, after_resid,
                     after_heldout, base_diag, after_diag, stages, chosen, verdict, job)
    report['markers'] = _markers(job.denoised, params, updated)
    report['replay'] = _replay(job, params, updated, dropped)
    report['tracker_faults'] = screen.summary()
    report['rejected'] = robust.account_rejections(screen)
    report['seconds'] = time.perf_counter() - started
    return Discovery(report=report, params=updated, stamps=job.model.stamps,
                     measured=job.model.measured,
                     baseline=job.model.measured - base_resid,
                     after=job.model.measured - after_resid, samples=samples)


def _orientation_measured(phi):
    """Tell whether the tracker reports orientation (not NaN, not one constant value)."""
    finite = phi[np.isfinite(phi)]
    return finite.size > 2 and np.ptp(finite) > 0


def _ambiguous(best, claimable, samples, floor_m):
    """
    Return the other claimable candidates that explain the data about as well as the best.

    Those not significantly worse on held-out data, or worse by an immaterial amount.
    """
    out = []
    sq_best = np.sum(best['fit'].heldout ** 2, axis=1)
    material = max(CLAIM_M, CLAIM_FLOOR_FRACTION * (floor_m or 0.0))
    for other in claimable:
        if other is best:
            continue
        sq = np.sum(other['fit'].heldout ** 2, axis=1)
        ok = np.isfinite(sq) & np.isfinite(sq_best)
        mean, se = res._cluster_mean((sq - sq_best)[ok], samples.unit[ok])
        z = mean / se if np.isfinite(se) and se > 0 else math.inf
        worse = math.sqrt(max(mean, 0.0))
        if z < AMBIGUOUS_Z or worse < material:
            out.append({'name': other['name'], 'model': other['fit'].names,
                        'paired_z': float(z), 'worse_rms_m': worse, 'entry': other})
    return out


def _attach_confounding(entries):
    """Flag pairs of effects whose fitted sensitivities are (almost) collinear."""
    fitted = [e for e in entries if e.get('fit') is not None]
    for e in fitted:
        e['confounded_with'] = []
    for i, a in enumerate(fitted):
        ja = a['fit'].jac[..., -1].reshape(-1)
        for b in fitted[i + 1:]:
            jb = b['fit'].jac[..., -1].reshape(-1)
            denom = np.linalg.norm(ja) * np.linalg.norm(jb)
            cos = float(ja @ jb / denom) if denom > 0 else 0.0
            if abs(cos) >= CONFOUNDED_COS:
                a['confounded_with'].append({'name': b['name'], 'cos': cos})
                b['confounded_with'].append({'name': a['name'], 'cos': cos})


def _verdict(heldout, noise, diagnostics):
    """``explained`` only if the held-out residual is noise: level and structure tests."""
    floor = noise['floor_m']
    where = [name for name, d in diagnostics.items() if d.get('structure')]
    if floor is None:
        return {'explained': False, 'excess_m': None, 'where': where,
                'reason': 'the noise floor is unknown (no replicate samples), so no residual '
                          'can be shown to be noise'}
    mse = _mse3(heldout)
    excess = math.sqrt(max(mse - floor ** 2, 0.0))
    limit = max(EXPLAINED_M, EXPLAINED_FLOOR_FRACTION * floor)
    level = excess > limit
    if level:
        where = ['level'] + where
    explained = not where
    if explained:
        reason = 'the held-out residual is consistent with the noise floor'
    else:
        reason = 'structure remains that the catalog does not explain: ' + ', '.join(where)
    return {'explained': explained, 'excess_m': excess, 'excess_limit_m': limit,
            'where': where, 'reason': reason}


def _effect_entries(fit, names=None):
    """One entry per effect of ``fit`` (or of ``names``), each parameter with its interval."""
    out = {}
    for j, part in enumerate(fit.effects):
        if names is not None and part.name not in names:
            continue
        entry = out.setdefault(part.name, {
            'name': part.name, 'parameters': {}, 'ci95': {}, 'se': {}, 'bounds': {},
            'at_bound': False, 'near_bound': [], 'meaning': EFFECTS[part.name].meaning})
        entry['parameters'][part.parameter] = float(fit.values[j])
        entry['ci95'][part.parameter] = [float(v) for v in fit.ci[j]]
        entry['se'][part.parameter] = float(fit.se[j])
        entry['bounds'][part.parameter] = [float(v) for v in part.bounds]
        if fit.at_bound[j]:
            entry['near_bound'].append(part.parameter)
            entry['at_bound'] = entry['at_bound'] or fit.at_bound[j] == 'at'
    for entry in out.values():
        if entry['near_bound']:
            entry['bound_note'] = (
                f'{", ".join(entry["near_bound"])} at or near its search bound: the effect is '
                'probably standing in for something else and its interval means little')
    return list(out.values())


def _candidate_entry(entry, base_rmse):
    effect = entry['effect']
    out = {'name': effect.name, 'identifiable': entry['identifiable'],
           'sensitivity_m': entry['sensitivity_m']}
    if not entry['identifiable']:
        steps = ', '.join(f'{p.parameter} by {(p.bounds[1] - p.bounds[0]) / (GRID_POINTS - 1):g}'
                          for p in effect.components)
        out.update(parameters={p.parameter: None for p in effect.components},
                   heldout_rmse_m=base_rmse, score=None, claimable=False,
                   note='unidentifiable: for these data the predictions do not move when '
                        f'{steps} either side of its current value, so it is not fitted')
        return out
    fit, ev = entry['fit'], entry['evidence']
    own, = _effect_entries(fit, {effect.name})
    out.update({'parameters': own['parameters'], 'ci95': own['ci95'],
                'near_bound': own['near_bound'],
                'model_parameters': {e['name']: e['parameters'] for e in _effect_entries(fit)},
                'heldout_rmse_m': _rmse(ev['heldout_mse']), 'score': ev['score'],
                'removed_rms_m': ev['removed_rms_m'], 'needed_rms_m': ev['needed_rms_m'],
                'folds_improved': ev['folds_improved'], 'folds': ev['folds'],
                'paired_z': ev['paired_z'], 'delta_bic': ev['delta_bic'],
                'checks': ev['checks'], 'claimable': ev['claimable'],
                'at_bound': any(b == 'at' for b in fit.at_bound), 'model': fit.names,
                'fold_values': {e.parameter: [float(v) for v in fit.fold_values[:, j]]
                                for j, e in enumerate(fit.effects) if e.name == effect.name}})
    if 'confounded_with' in entry:
        out['confounded_with'] = entry['confounded_with']
    if entry.get('selected'):
        out['selected'] = True
    if 'ambiguous_with' in entry:
        out['ambiguous_with'] = [{k: v for k, v in a.items() if k != 'entry'}
                                 for a in entry['ambiguous_with']]
    return out


def _report(recording, params, updated, samples, noise, base_resid, after_resid,
            after_heldout, base_diag, after_diag, stages, chosen, verdict, job):
    base_mse = _mse3(base_resid)
    base_rmse = _rmse(base_mse)
    err = np.linalg.norm(base_resid, axis=1)
    final = chosen[-1] if chosen else None
    selected = _effect_entries(final) if final else []
    stage_reports = [[_candidate_entry(e, base_rmse if i == 0 else None) for e in entries]
                     for i, entries in enumerate(stages)]
    length = params.length
    return {
        'synthetic': bool(recording.synthetic or recording.metadata.get('synthetic', False)),
        'description': recording.description,
        'length_m': params.length,
        'samples': int(samples.size),
        'holds': int(samples.n_holds), 'folds': int(job.blocks.max() + 1),
        'jackknife_groups': int(job.groups.max() + 1),
        'fit_tension_denoising': job.denoise_info,
        'baseline': {'rmse_m': base_rmse, 'max_m': float(np.max(err)),
                     'heldout_rmse_m': base_rmse,
                     'rmse_percent_of_length': 100 * base_rmse / length},
        'selected_effects': selected,
        'after': {'rmse_m': _rmse(_mse3(after_resid)),
                  'max_m': float(np.nanmax(np.linalg.norm(after_resid, axis=1))),
                  'heldout_rmse_m': _rmse(_mse3(after_heldout)),
                  'rmse_percent_of_length': 100 * _rmse(_mse3(after_heldout)) / length},
        'noise_floor_m': noise['floor_m'],
        'noise': noise,
        'explained': verdict['explained'],
        'verdict': verdict,
        'candidates': stage_reports[0] if stage_reports else [],
        'later_stages': stage_reports[1:],
        'diagnostics': {'baseline': base_diag, 'after': after_diag},
        'params_changed': {c.field: [float(c.value(params)), float(c.value(updated))]
                           for e in EFFECTS.values() for c in e.components
                           if c.value(params) != c.value(updated)},
        'evaluations': job.evaluations,
    }


def _replay(job, params, updated, dropped):
    """RMSE with the tensions as recorded (what ``softarm replay`` reports), before/after."""
    out = {'note': 'predictions from the raw measured tensions, as softarm replay makes them; '
                   'the analysis above uses denoised tensions (errors in variables)',
           'dropped_samples': dropped}
    for name, p in (('baseline_rmse_m', params), ('after_rmse_m', updated)):
        out[name] = _rmse(_mse3(job.raw.residual(p)))
    return out


def _markers(recording, params, updated):
    """Shape error at the flange markers (analysis.replay), baseline and after."""
    if recording.markers is None or recording.marker_stamps is None or \
            not recording.markers.shape[0]:
        return None
    arc = replay.marker_arc_positions(params.length, recording.markers.shape[1],
                                      recording.metadata.get('marker_arc_positions'))
    out = {'markers': int(arc.size), 'arc_positions_m': arc.tolist()}
    for name, p in (('baseline', params), ('after', updated)):
        at = predict(p, recording, stamps=recording.marker_stamps)
        points = np.full(recording.markers.shape, np.nan)
        if at.result is not None:
            points[at.covered] = replay.points_along(at.result, arc)
            points[at.covered, :, :2] = register(p, points[at.covered, :, :2])
        points[~at.valid] = np.nan
        out[name] = replay.shape_stats(recording.markers, points, params.length)
    return out
