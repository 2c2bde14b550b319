"""
Stiffness calibration on a time series, held out in time: the stages of ``discover``.

A 3-D arm's recording, with holds or without (a controller's smooth trajectory), is fitted
through the discovery pipeline's stages: every sample used (tensions denoised, residuals
binned), tracker faults screened in time, the noise floor from the high-frequency residual
(or the holds, where there are some), a Gauss-Newton fit of the stiffness knobs on all
samples and, for the held-out figure, a refit without each contiguous time block predicted
on the block. The knobs are those of the static-case fit (``analysis.cases.knobs``): the
body's modulus, EI scale and EI slope, or the linear EI law of eq. (35) and a factor on the
AE law of eq. (36).
"""
from dataclasses import dataclass
import math

import numpy as np

from softarm_model.analysis.cases.knobs import default_knobs, KNOBS, LAW_KNOBS, LOG_KNOBS
from softarm_model.analysis.discover.fitting import Discoverer
from softarm_model.analysis.discover.pipeline import score_baseline
from softarm_model.analysis.discover.predictor import with_effects
from softarm_model.model.effects import arm_params

ITERATIONS = 8          # Gauss-Newton steps at most (each: a Jacobian, a trial)
LOG_SPAN = math.log(4.0)   # a scale knob is searched within a factor 4 of its start
SLOPE_SPAN = 2.0        # the EI law slope within +-2 intercepts over its tension range


@dataclass(frozen=True)
class Knob:
    """A stiffness knob as the fitter sees an effect: a bounded scalar with its setter."""

    name: str
    meaning: str
    null: float             # its start (a log knob: 0, the params as given)
    bounds: tuple
    setter: object

    kind = 'mechanics'

    @property
    def parameter(self):
        """Return the knob's name."""
        return self.name

    @property
    def components(self):
        """Return the scalar parameters: itself."""
        return (self,)

    def apply(self, params, value):
        """Return ``params`` with the knob set to ``value``."""
        return self.setter(params, value)

    def value(self, params):
        """Return the start of the knob, where the fitter begins."""
        return self.null

    def physical(self, value):
        """Return the reported value: a log knob's factor, else the value."""
        return math.exp(value) if self.name in LOG_KNOBS else float(value)


def series_knobs(params, names=None):
    """Return the ``Knob`` s calibrated for ``params`` (``names`` or ``default_knobs``)."""
    names = tuple(names or default_knobs(params))
    out = []
    for name in names:
        if name in KNOBS:
            meaning, start, bounds, setter = KNOBS[name]
            if name in LOG_KNOBS:
                bounds = (-LOG_SPAN, LOG_SPAN)
        elif name in LAW_KNOBS:
            meaning, getter, bounds, setter = LAW_KNOBS[name]
            start = getter(params) if callable(getter) else getter
            if name in LOG_KNOBS:
                start, bounds = 0.0, (-LOG_SPAN, LOG_SPAN)
            elif name == 'ei_coef_0':
                bounds = (start / 4.0, start * 4.0)
            elif name == 'ei_coef_1':
                intercept = params.ei.coefficients[-1]
                top = max(params.ei.calibrated_range[1], 1.0)
                bounds = (start - SLOPE_SPAN * intercept / top,
                          start + SLOPE_SPAN * intercept / top)
        else:
            raise ValueError(f'unknown stiffness knob {name!r}; the knobs are '
                             f'{sorted(set(KNOBS) | set(LAW_KNOBS))}')
        out.append(Knob(name, meaning, float(start), tuple(float(b) for b in bounds), setter))
    return out


@dataclass(frozen=True)
class SeriesCalibration:
    """Result of ``calibrate_series``: the fitted params, values, intervals and errors."""

    params: object              # the input params with the fitted knobs
    knobs: tuple                # Knob, in fit order
    values: np.ndarray          # fitted knob values (log knobs: the log factor)
    ci95: np.ndarray            # (k, 2) jackknife over contiguous groups
    fold_values: np.ndarray     # (folds, k)
    start_resid: np.ndarray     # (n, 3) measured minus predicted, the params as given
    heldout_resid: np.ndarray   # (n, 3) each block predicted by the fit without it
    fitted_resid: np.ndarray    # (n, 3) the full fit
    noise: dict                 # residuals.noise_floor
    samples: int
    holds: int
    folds: int
    screen: object              # analysis.robust.Screen
    evaluations: int


def calibrate_series(recording, params, knobs=None, folds=5, tracker_noise=None):
    """Fit the stiffness ``knobs`` of ``params`` to a time series; return the result."""
    knobs = series_knobs(params, knobs)
    if not arm_params(params).spatial:
        raise ValueError('the time-series calibration is for 3-D arms; a planar arm '
                         'calibrates on its static holds')
    job = Discoverer(recording, params, tracker_noise)
    first = score_baseline(job, recording, params, folds, tracker_noise)
    needed = 10 * len(knobs)
    if job.model.size < needed:
        raise ValueError(f'{job.model.size} usable tracker samples; {len(knobs)} stiffness '
                         f'parameters need at least {needed}')
    start = [k.null for k in knobs]
    fit = job.fit(knobs, start, math.inf, iterations=ITERATIONS)
    job.final_intervals(fit)
    fitted = with_effects(params, knobs, fit.values)
    return SeriesCalibration(
        params=fitted, knobs=tuple(knobs), values=np.asarray(fit.values, dtype=float),
        ci95=np.asarray(fit.ci, dtype=float), fold_values=np.asarray(fit.fold_values),
        start_resid=first.resid, heldout_resid=fit.heldout, fitted_resid=fit.resid,
        noise=first.noise, samples=int(job.model.size), holds=int(first.samples.n_holds),
        folds=int(job.blocks.max() + 1), screen=first.screen,
        evaluations=job.evaluations)
