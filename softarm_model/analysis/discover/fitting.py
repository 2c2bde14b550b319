"""Discovery stage 2b: candidate fits (grid, Brent, Gauss-Newton), held-out folds, jackknife."""
import dataclasses
from dataclasses import dataclass
import math

import numpy as np
from scipy import optimize, stats

from softarm_model.analysis.discover.predictor import blocks, box_lstsq, Predictor, with_effects
from softarm_model.analysis.discover.rules import BIN_S, FIT_SAMPLES, FIT_SAMPLES_3D, \
    GRID_POINTS, GRID_STRIDE_3D, JACKKNIFE_GROUPS, NEAR_BOUND_FRACTION, penalised_sse, \
    STEP_FRACTION, UNIDENTIFIABLE_M
from softarm_model.analysis.discover.tensions import denoised_tensions
from softarm_model.model import effects
from softarm_model.model.effects import label, parts_of


@dataclass
class Fit:
    """One model (a list of effects) fitted on the full recording and scored by blocks."""

    effects: list
    values: np.ndarray
    resid: np.ndarray            # (n, 3) residual of the full fit
    phi: np.ndarray
    jac: np.ndarray              # binned Jacobian
    heldout: np.ndarray          # (n, 3) residual of each block predicted by its fold fit
    fold_values: np.ndarray
    ci: np.ndarray               # (k, 2) 95 % intervals (final_intervals recomputes them)
    se: np.ndarray
    sensitivity: float
    at_bound: list
    binned_resid: np.ndarray = None

    @property
    def names(self):
        """Return the effect names, each multi-parameter effect once."""
        return list(dict.fromkeys(label(e) for e in self.effects))


class Discoverer:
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
        # A planar arm is fitted in its plane; a 3-D arm on all three axes.
        self.axes = 3 if effects.arm_params(params).spatial else 2
        self.jac_rows = None
        self.set_index(self._analysed_index(recording, params))

    def set_index(self, index):
        """Analyse the tracker samples ``index``."""
        self.index = index
        self.model = Predictor(self.denoised, index)
        self.raw = Predictor(self.recording, index)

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
        stamps = recording.tracker_stamps
        shift = effects.clock_reach(params, stamps)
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
        self.blocks = blocks(samples, k_folds)
        self.groups = blocks(samples, min(JACKKNIFE_GROUPS, max(n_units, 3)))
        coarse = FIT_SAMPLES_3D if self.axes == 3 else FIT_SAMPLES
        stride = max(1, math.ceil(samples.size / coarse))
        self.fit_rows = np.arange(0, samples.size, stride)
        self.grid_rows = self.fit_rows[::GRID_STRIDE_3D] if self.axes == 3 else self.fit_rows
        # Bins never straddle a hold/ramp unit, so every bin lies in one block and one group.
        start = samples.stamps[0] if samples.size else 0.0
        window = np.floor((samples.stamps - start) / BIN_S).astype(int)
        new = np.concatenate([[True], (window[1:] != window[:-1]) |
                              (samples.segment[1:] != samples.segment[:-1])])
        self.bins = np.cumsum(new) - 1
        self.bin_count = np.bincount(self.bins).astype(float)
        first = np.flatnonzero(new)
        # 3-D: the Jacobian at each bin's first sample stands for the bin (rules.py).
        self.jac_rows = first if self.axes == 3 else None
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
        """Differentiate the prediction by each effect value: (n, axes, k), central differences."""
        jac = np.empty((self.model.size, self.axes, len(effects)))
        for j, effect in enumerate(effects):
            lo, hi = effect.bounds
            h = STEP_FRACTION * (hi - lo)
            up, down = min(values[j] + h, hi), max(values[j] - h, lo)
            v_up, v_down = list(values), list(values)
            v_up[j], v_down[j] = up, down
            rows = self.jac_rows
            key = 'jac' if rows is None else 'jac_bins'
            # 3-D: each side warm-started from the solve at ``values`` (fit's last on all).
            r_up = self.model.residual(with_effects(self.params, effects, v_up), rows, key,
                                       like=rows is not None)
            r_dn = self.model.residual(with_effects(self.params, effects, v_down), rows, key,
                                       like=rows is not None)
            column = -(r_up - r_dn)[:, :self.axes] / (up - down)
            jac[:, :, j] = column if rows is None else column[self.bins]
        return np.nan_to_num(jac)

    def scalar_fit(self, base, effect):
        """
        Grid then bounded Brent on the coarse-fit rows: (value, sensitivity [m], residual).

        In 3-D the grid (and the sensitivity) sees every other coarse-fit row
        (``GRID_STRIDE_3D``). ``residual``: the coarse-fit rows' residual at ``value`` (the
        3-D screen's).
        """
        rows = self.fit_rows
        lo, hi = effect.bounds
        grid = np.unique(np.clip(np.concatenate([np.linspace(lo, hi, GRID_POINTS),
                                                 [effect.null, effect.value(base)]]), lo, hi))
        key = 'grid' if self.grid_rows.size < rows.size else 'fit'
        residuals = [self.model.residual(effect.apply(base, g), self.grid_rows, key)
                     for g in grid]
        sse = np.array([penalised_sse(r, self.axes) for r in residuals])
        # Sensitivity near the current value: how far the predictions move between the grid
        # points either side of it (a clock shift inside long static holds moves nothing,
        # even if a large shift would reach the ramps between them).
        at = int(np.argmin(np.abs(grid - effect.value(base))))
        near = residuals[min(at + 1, grid.size - 1)] - residuals[max(at - 1, 0)]
        moved = np.linalg.norm(near[:, :self.axes], axis=1)
        sensitivity = float(np.nanmax(moved)) if np.isfinite(moved).any() else 0.0
        best = int(np.argmin(sse))
        if sensitivity < UNIDENTIFIABLE_M:
            return effect.value(base), sensitivity, None
        a, b = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
        tried = {}

        def objective(v):
            tried[v] = self.model.residual(effect.apply(base, v), rows, 'fit')
            return penalised_sse(tried[v], self.axes)

        found = optimize.minimize_scalar(objective, bounds=(a, b), method='bounded',
                                         options={'xatol': 2e-3 * (hi - lo)})
        value = min(tried, key=lambda v: abs(v - found.x))   # the point it returns
        if key == 'grid':
            # The grid saw fewer rows. Brent's bracket holds a best point inside it; it stops
            # short of a bound, so a best point there is scored again on Brent's rows.
            if 0 < best < grid.size - 1:
                return float(value), sensitivity, tried[value]
            sse[best] = objective(grid[best])
            residuals[best] = tried[grid[best]]
        if found.fun <= sse[best]:
            return float(value), sensitivity, tried[value]
        return float(grid[best]), sensitivity, residuals[best]

    def coarse_gain(self, base_resid, residual):
        """
        Return the RMS [m] a coarse fit removes on the coarse-fit rows.

        ``base_resid``: the residual of the model it extends on every analysed sample
        (already solved); ``residual``: the coarse fit's on the coarse-fit rows.
        """
        if residual is None:
            return 0.0
        before = base_resid[self.fit_rows, :self.axes]
        after = residual[:, :self.axes]
        ok = np.isfinite(before).all(axis=1) & np.isfinite(after).all(axis=1)
        if not ok.any():
            return 0.0
        gain = np.mean(np.sum(before[ok] ** 2, axis=1)) - np.mean(np.sum(after[ok] ** 2, axis=1))
        return math.sqrt(max(float(gain), 0.0))

    def multi_start(self, base, effect, reference=None):
        """
        Start a multi-parameter effect at its current values: (values, sensitivity [m], residual).

        The Gauss-Newton polish of ``fit`` takes it from there (such effects are close to
        linear near null); the sensitivity is the least any one parameter moves the
        predictions over one grid step either side. With ``reference`` (the residual of
        ``base`` on every analysed sample), ``residual`` is the coarse fit's on the coarse-fit
        rows: one bounded Gauss-Newton step from the start, its Jacobian the differences over
        those grid steps (the 3-D screen's; no further prediction but the step's). Else None.
        """
        rows = self.fit_rows
        values = list(effect.value(base))
        parts = parts_of(effect, base)
        moved, columns = [], []
        for j, part in enumerate(parts):
            lo, hi = part.bounds
            step = (hi - lo) / (GRID_POINTS - 1)
            up, down = list(values), list(values)
            up[j], down[j] = min(values[j] + step, hi), max(values[j] - step, lo)
            r_up = self.model.residual(effect.apply(base, up), rows, 'fit')
            r_dn = self.model.residual(effect.apply(base, down), rows, 'fit')
            norm = np.linalg.norm((r_up - r_dn)[:, :self.axes], axis=1)
            moved.append(float(np.nanmax(norm)) if np.isfinite(norm).any() else 0.0)
            columns.append(-(r_up - r_dn)[:, :self.axes] / (up[j] - down[j]))
        if reference is None or min(moved) < UNIDENTIFIABLE_M:
            return values, min(moved), None
        jac = np.stack(columns, axis=-1)
        before = reference[rows, :self.axes]
        ok = np.isfinite(before).all(axis=1) & np.isfinite(jac).all(axis=(1, 2))
        if not ok.any():
            return values, min(moved), None
        lower = np.array([p.bounds[0] for p in parts]) - values
        upper = np.array([p.bounds[1] for p in parts]) - values
        delta = box_lstsq(jac[ok].reshape(-1, len(parts)), before[ok].reshape(-1), lower, upper)
        stepped = np.clip(np.array(values) + delta, lower + values, upper + values)
        return values, min(moved), self.model.residual(effect.apply(base, list(stepped)), rows,
                                                       'fit')

    def fit(self, effects, start, sensitivity, iterations=None):
        """
        Fit ``effects`` from ``start`` and score them.

        A Gauss-Newton polish on all (binned) samples, then the fold fits, the held-out
        predictions and the block jackknife. ``iterations``: Gauss-Newton steps at most,
        each halved while it does not lower the error (calibration from a distant start);
        by default one step for one effect, two for several, as discovery polishes.
        """
        lower = np.array([e.bounds[0] for e in effects])
        upper = np.array([e.bounds[1] for e in effects])
        values = np.clip(np.array(start, dtype=float), lower, upper)
        k = len(effects)
        full, phi, _ = self.model.run(with_effects(self.params, effects, values))
        resid = self.binned(full[:, :self.axes])
        sse = float(np.sum(resid ** 2))
        jac = None
        moved = False
        for _ in range(iterations or (2 if k > 1 else 1)):
            jac = self.binned(self.jacobian(effects, values))
            moved = False
            step = box_lstsq(jac.reshape(-1, k), resid.reshape(-1), lower - values,
                             upper - values)
            for _ in range(4 if iterations else 1):
                trial = np.clip(values + step, lower, upper)
                full_t, phi_t, _ = self.model.run(with_effects(self.params, effects, trial))
                r_t = self.binned(full_t[:, :self.axes])
                sse_t = float(np.sum(r_t ** 2))
                if sse_t < sse:
                    break
                step = step / 2
            if sse_t >= sse:
                break
            gain, values, resid, sse = sse - sse_t, trial, r_t, sse_t
            full, phi, moved = full_t, phi_t, True
            if gain < 1e-6 * sse:
                break
        if iterations and moved:
            jac = self.binned(self.jacobian(effects, values))   # at the fitted values

        def refit(keep):
            return np.clip(values + box_lstsq(jac[keep].reshape(-1, k),
                                              resid[keep].reshape(-1),
                                              lower - values, upper - values), lower, upper)

        heldout = np.full((self.model.size, 3), np.nan)
        fold_values = []
        for b in range(self.blocks.max() + 1):
            rows = np.flatnonzero(self.blocks == b)
            fold = refit(self.bin_block != b)
            fold_values.append(fold)
            heldout[rows] = self.model.residual(with_effects(self.params, effects, fold), rows,
                                                f'fold{b}', like=self.axes == 3)
        ci, se = self.jackknife(effects, values, full, jac, resid, one_sided=False)
        # At a bound of its plausible range (other than the neutral value): the effect is
        # probably standing in for something else, and the interval means little.
        at_bound = [bound_state(v, lo, hi, e.null)
                    for v, lo, hi, e in zip(values, lower, upper, effects)]
        return Fit(effects, values, full, phi, jac, heldout, np.array(fold_values), ci, se,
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
                r = self.model.residual(with_effects(self.params, effects, shifted), None, 'jac')
                side[..., j] = -(self.binned(r[:, :self.axes]) -
                                 self.binned(full[:, :self.axes])) / (moved - values[j])
            sides[0 if sign > 0 else 1] = side
        deltas = []
        for group in range(g):
            keep = self.bin_group != group
            r = resid[keep].reshape(-1)
            delta = box_lstsq(jac[keep].reshape(-1, k), r, lower, upper)
            if one_sided:
                chosen = np.where(delta >= 0, 0, 1)
                side = np.stack([sides[c][keep][..., j] for j, c in enumerate(chosen)], -1)
                delta = box_lstsq(side.reshape(-1, k), r, lower, upper)
            deltas.append(delta)
        deltas = np.array(deltas)
        centred = deltas - deltas.mean(axis=0)
        scale = (g - 1) / g
        se = np.sqrt(scale * np.sum(centred ** 2, axis=0))
        below = np.sqrt(2 * scale * np.sum(np.where(centred < 0, centred, 0) ** 2, axis=0))
        above = np.sqrt(2 * scale * np.sum(np.where(centred > 0, centred, 0) ** 2, axis=0))
        t = stats.t.ppf(0.975, g - 1)
        return np.stack([values - t * below, values + t * above], axis=-1), se


def bound_state(value, lo, hi, null):
    """
    Return 'at' / 'near' a search bound (other than the neutral value), else None.

    A bound that is the neutral value (a payload or friction at its physical floor of 0)
    does not count: a small mass near it is a small effect, not a stand-in.
    """
    if abs(value - null) <= 1e-3 * (hi - lo):
        return None
    gaps = [abs(value - b) for b in (lo, hi) if abs(b - null) > 1e-3 * (hi - lo)]
    if not gaps:
        return None
    gap = min(gaps)
    if gap <= 1e-3 * (hi - lo):
        return 'at'
    return 'near' if gap <= NEAR_BOUND_FRACTION * (hi - lo) else None
