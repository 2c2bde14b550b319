"""
Static multi-marker recordings of a 3-D arm: calibrate and discover on the cases.

A recording whose metadata lists static ``cases`` (name, tensions, start_s/end_s from the
bag start; docs/replay.md) and whose params define markers is fitted on every marker, not
the tip alone. Each case is one static shape: its mean marker positions are the data, the
errors are 3-D Euclidean per sample (as the SoRoMoX authors report them). Every held-out
figure comes from leave-one-case-out: case k is predicted by parameters fitted on the
other cases only.

A time-series recording of a 3-D arm (no ``cases`` in its metadata) is fitted the same way
on its static holds (``analysis.holds.find_holds``): each hold becomes a case, with the
hold's mean tensions and its tendon directions (friction, eq. 1); the data are the tip
tracker and the params' markers, or the tip alone when the params define none.
"""
from dataclasses import dataclass, replace
import math
import time

import numpy as np
from scipy.optimize import least_squares

from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import directions_at, tensions_at
from softarm_model.model import solve, StiffnessLaw
from softarm_model.model.effects import arm_params, EFFECTS, marker_effects, sensor_pose, \
    tendon_effects

FAILED_M = 0.5              # residual per coordinate of a case whose solve fails [m]
CLAIM_M = 0.25e-3           # held-out mean marker error an effect must remove [m]
CLAIM_FOLD_FRACTION = 0.75  # share of held-out cases that must improve (discover.py's rule)
CLAIM_Z = 1.5               # paired z over the cases: the gain is not one case's
MIN_AFFECTED = 3            # cases an effect must move to be judged (share and z)
MOVED_M = 1e-6              # a held-out prediction moved by more than this is affected [m]
TOL = 1e-6                  # least-squares xtol and ftol (the gains are judged at 0.25 mm)
SLOPE_BOUND = 0.2           # |d factor / d tension| of a body law [1/N]
# Catalog effects that act on a static 3-D arm (time and friction do not).
STATIC_EFFECTS = ('base_tilt',)
# ... and those offered on static cases only when named (``effects``): on the measured
# SoRoMoX cases a 6-parameter frame turn would stand in for what the model lacks.
STATIC_ON_REQUEST = ('tracker_registration',)
# ... and on the holds of a time series (loading and unloading holds carry friction).
HOLD_EFFECTS = ('base_tilt', 'sensor_offset', 'tip_payload', 'tendon_friction',
                'tension_offset', 'tracker_registration')
TIP = 'tip'                 # the one marker of params without marker_points: the tip tracker


@dataclass(frozen=True)
class Case:
    """One static case: tracker sample indices, tensions and the measured markers."""

    name: str
    index: np.ndarray       # tracker samples of the case
    tensions: np.ndarray    # (tendons,) [N]
    samples: np.ndarray     # (n, markers, 3): the PoseArray markers, then the tip tracker
    mean: np.ndarray        # (markers, 3)
    directions: np.ndarray = None   # (tendons,) of a hold; None: pulling (static cases)


def case_index(recording, start=None):
    """Tracker sample indices of each case in the metadata ``cases``: [(name, index)]."""
    stamps = recording.tracker_stamps
    if start is None:
        firsts = [s[0] for s in (recording.tension_stamps, stamps) if s.size]
        start = min(firsts) if firsts else 0.0
    out = []
    for case in recording.metadata.get('cases') or ():
        t = stamps - start
        idx = np.flatnonzero((t >= case['start_s']) & (t <= case['end_s']))
        if idx.size:
            out.append((str(case.get('name', case.get('case'))), idx))
    return out


def marker_names(params):
    """Return the names of the fitted points: the params' markers, or the tip tracker."""
    return [m.name for m in arm_params(params).markers] or [TIP]


def from_holds(recording):
    """Return True when the recording lists no static cases: its holds are the cases."""
    return not recording.metadata.get('cases')


def hold_cases(recording, params):
    """Return the static holds of a time-series recording as ``Case`` s (at least 3)."""
    arm = arm_params(params)
    count = 1 + (recording.markers.shape[1] if recording.markers is not None else 0)
    if count != max(len(arm.markers), 1):
        raise ValueError(f'the bag has {count} markers (tip tracker + {count - 1} on '
                         f'/tracker/markers), the params define {len(arm.markers)}')
    if count > 1 and not np.array_equal(recording.marker_stamps, recording.tracker_stamps):
        raise ValueError('the markers must share the tip tracker stamps to fit the holds')
    cases = []
    for hold in find_holds(recording):
        idx, samples = _finite_samples(recording, hold.tracker_index, count)
        if not idx.size:
            continue
        middle = np.array([0.5 * (hold.start + hold.end)]) - params.time_offset
        directions = directions_at(recording, middle, params.direction_threshold,
                                   lag_free=True)[0]
        cases.append(Case(f'hold{len(cases) + 1}', idx, np.maximum(hold.tensions, 0.0),
                          samples, samples.mean(axis=0), directions.astype(float)))
    if len(cases) < 3:
        raise ValueError(f'the recording has {len(cases)} static holds with tracker samples; '
                         f'at least 3 are needed to fit a 3-D arm on its holds')
    return cases


def _finite_samples(recording, idx, count):
    """Return the tracker indices whose markers and tip are all finite, and those points."""
    samples = np.concatenate([recording.markers[idx], recording.tip[idx, None]], axis=1) \
        if count > 1 else recording.tip[idx, None]
    keep = np.all(np.isfinite(samples), axis=(1, 2))
    return idx[keep], samples[keep]


def static_cases(recording, params):
    """Return the ``Case`` list of a static recording (ValueError when it has none)."""
    if from_holds(recording):
        return hold_cases(recording, params)
    arm = arm_params(params)
    if not arm.markers:
        raise ValueError('the params define no markers (marker_points): nothing to fit')
    count = 1 + (recording.markers.shape[1] if recording.markers is not None else 0)
    if count != len(arm.markers):
        raise ValueError(f'the bag has {count} markers (tip tracker + {count - 1} on '
                         f'/tracker/markers), the params define {len(arm.markers)}')
    if count > 1 and not np.array_equal(recording.marker_stamps, recording.tracker_stamps):
        raise ValueError('the markers must share the tip tracker stamps in a static recording')
    found = case_index(recording)
    if len(found) < 3:
        raise ValueError(f'the recording lists {len(found)} static cases with tracker samples '
                         f'in its metadata (cases); at least 3 are needed')
    cases = []
    for name, idx in found:
        idx, samples = _finite_samples(recording, idx, count)
        if not idx.size:
            continue
        tensions, _ = tensions_at(recording, recording.tracker_stamps[idx[idx.size // 2:][:1]])
        cases.append(Case(name, idx, np.maximum(tensions[0], 0.0), samples,
                          samples.mean(axis=0)))
    return cases


def predict_cases(params, tensions, directions=None):
    """Predicted markers (cases, markers, 3): defined markers, the last as the tip tracker."""
    arm = arm_params(params)
    result = solve(arm, np.asarray(tensions, dtype=float), directions=directions)
    if result.markers is None or not arm.markers:
        points = np.array(result.sensor, dtype=float)[:, None]
    else:
        points = np.array(result.markers, dtype=float)
        points[:, -1] = result.sensor
    # A converged shape farther out than twice the arm is a non-physical branch.
    wild = np.any(np.linalg.norm(points, axis=-1) > 2.0 * arm.length, axis=1)
    points[~result.ok | wild] = np.nan
    return sensor_pose(params, points, None)[0]    # the tracker frame (tracker_registration)


# Calibration knobs: (name, meaning, start, bounds, apply(params, value)).
def _scale_body(params, factor):
    arm = arm_params(params)
    body = arm.body
    if body is None or body.kind != 'radius':
        raise ValueError('calibrating a static 3-D arm needs a body given by radius and '
                         'youngs_modulus (body.radius)')
    return params.replace(body=replace(body, youngs_modulus=body.youngs_modulus * factor))


def _law(params, name, slope):
    body = arm_params(params).body
    law = tuple(getattr(body, name))
    base = law[-1] if law else 1.0
    return params.replace(body=replace(body, **{name: (float(slope), base)}))


KNOBS = {
    'ae_scale': ('AE(s) (and EI, GJ) scaled: body.youngs_modulus multiplied', 0.0,
                 (math.log(0.1), math.log(10.0)),
                 lambda p, v: _scale_body(p, math.exp(v))),
    'ei_scale': ('EI(s) scaled further: ei_scale multiplied', 0.0,
                 (math.log(0.1), math.log(10.0)),
                 lambda p, v: p.replace(ei_scale=p.ei_scale * math.exp(v))),
    'ei_slope': ('EI factor 1 + a T_bend (body.ei_law = [a, 1]) [1/N]', 0.0,
                 (-0.009, SLOPE_BOUND), lambda p, v: _law(p, 'ei_law', v)),
    'ae_slope': ('AE factor 1 + b T_axial (body.ae_law = [b, 1]) [1/N]', 0.0,
                 (-0.009, SLOPE_BOUND), lambda p, v: _law(p, 'ae_law', v)),
}
CALIBRATE_KNOBS = ('ae_scale', 'ei_scale', 'ei_slope')


def _ei_coefficient(params, power, value):
    law = params.ei
    if len(law.coefficients) != 2:
        raise ValueError(f'calibrating a 3-D arm without a body needs a linear ei law (2 '
                         f'coefficients, eq. 35), the params give {len(law.coefficients)}')
    coefficients = list(law.coefficients)
    coefficients[1 - power] = float(value)
    return params.replace(ei=StiffnessLaw(tuple(coefficients), law.calibrated_range))


def _scale_ae_law(params, factor):
    law = params.ae
    return params.replace(ae=StiffnessLaw(tuple(c * factor for c in law.coefficients),
                                          law.calibrated_range))


# Knobs of an arm described by the laws of eq. (35)-(36) (no body): the linear EI law's
# coefficients and a factor on the whole AE law (its drive, the tension sum, moves the tip
# along the axis only).
LAW_KNOBS = {
    'ei_coef_1': ('EI law slope a of EI = a T_bend + b (ei.coefficients[0]) [N m^2/N]',
                  lambda p: p.ei.coefficients[0], (-0.05, 0.05),
                  lambda p, v: _ei_coefficient(p, 1, v)),
    'ei_coef_0': ('EI law intercept b of EI = a T_bend + b (ei.coefficients[1]) [N m^2]',
                  lambda p: p.ei.coefficients[-1], (1e-4, 1.0),
                  lambda p, v: _ei_coefficient(p, 0, v)),
    'ae_law_scale': ('AE law (eq. 36) multiplied: ae.coefficients scaled', 0.0,
                     (math.log(0.1), math.log(10.0)),
                     lambda p, v: _scale_ae_law(p, math.exp(v))),
}
LOG_KNOBS = ('ae_scale', 'ei_scale', 'ae_law_scale')


def default_knobs(params):
    """Knobs calibrated by default: the body's (``CALIBRATE_KNOBS``) or the laws'."""
    return CALIBRATE_KNOBS if arm_params(params).body is not None else tuple(LAW_KNOBS)


def _effect_knob(effect):
    lo, hi = effect.bounds
    return (effect.meaning, effect.null, (lo, hi), effect.apply)


# A multi-parameter effect (tracker_registration) is one scalar knob per parameter, named
# ``<effect>.<parameter>``: its knobs are screened, claimed and reported together.
def effect_knobs(effect, params):
    """Return the knobs of one catalog effect: {knob name: knob}."""
    parts = effect.parts_of(params) if hasattr(effect, 'parts_of') else effect.components
    if len(parts) == 1:
        return {parts[0].parameter: _effect_knob(parts[0])}
    return {f'{effect.name}.{p.parameter}': _effect_knob(p) for p in parts}


def knob_groups(table):
    """Return {candidate: knob names}: one knob each, a multi-parameter effect's together."""
    groups = {}
    for name in table:
        head = name.split('.')[0]
        multi = head in EFFECTS and len(EFFECTS[head].components) > 1
        groups.setdefault(head if multi else name, []).append(name)
    return {k: tuple(v) for k, v in groups.items()}


def _claimed(name, group, values, ci, table):
    """Return the selected-effect entry of a candidate: one estimate, or one per parameter."""
    half = list(ci) if ci else [None] * len(group)
    if len(group) == 1:
        return {'effect': name, 'estimate': float(values[0]), 'meaning': table[name][0]}, \
            half[0]
    keys = [k.split('.', 1)[1] for k in group]
    ci95 = {k: None if h is None else [float(v - h), float(v + h)]
            for k, v, h in zip(keys, values, half)}
    return {'effect': name, 'parameters': dict(zip(keys, map(float, values))), 'ci95': ci95,
            'meaning': EFFECTS[name].meaning}, None


class Fitter:
    """Least squares of every marker over the cases, with a given set of knobs."""

    def __init__(self, params, cases, knobs, extra=None):
        self.params, self.cases = params, cases
        self.table = dict(KNOBS, **LAW_KNOBS, **(extra or {}))
        self.knobs = tuple(knobs)
        self.tensions = np.array([c.tensions for c in cases])
        self.directions = None if any(c.directions is None for c in cases) else \
            np.array([c.directions for c in cases])
        self.means = np.array([c.mean for c in cases])
        self.evaluations = 0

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

    def apply(self, values):
        """Return the params with the knob values applied (in ``knobs`` order)."""
        params = self.params
        for name, value in zip(self.knobs, values):
            params = self.table[name][3](params, value)
        return params

    def predict(self, values, rows):
        """
        Predicted markers of the cases ``rows``.

        Every case is solved in one batch (warm starts between neighbours keep one branch),
        whichever rows are asked for: the tensions are inputs, not data, so a held-out
        case stays held out.
        """
        self.evaluations += 1
        return predict_cases(self.apply(values), self.tensions,
                             self.directions)[np.asarray(rows)]

    def residual(self, values, rows):
        diff = self.predict(values, rows) - self.means[rows]
        return np.where(np.isfinite(diff), diff, FAILED_M).ravel()

    def fit(self, rows, start=None):
        """Fit the knobs on the cases ``rows``; return (values, least-squares result)."""
        x0 = self.start() if start is None else np.asarray(start, dtype=float)
        lo = np.array([self.table[k][2][0] for k in self.knobs])
        hi = np.array([self.table[k][2][1] for k in self.knobs])
        x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
        if not self.knobs:
            return x0, None
        fit = least_squares(self.residual, x0, bounds=(lo, hi), args=(np.asarray(rows),),
                            diff_step=1e-4, x_scale='jac', xtol=TOL, ftol=TOL)
        return fit.x, fit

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
        errors = errors[np.isfinite(errors)]
        mean = float(errors.mean()) if errors.size else None
        out.append({'name': name, 'mean': mean,
                    'rms': float(np.sqrt(np.mean(errors ** 2))) if errors.size else None,
                    'max': float(errors.max()) if errors.size else None,
                    'mean_percent_length': None if mean is None else 100.0 * mean / length})
    return out


def case_errors(cases, points):
    """Per case: mean over samples of the 3-D error of each marker [m] (cases, markers)."""
    return np.array([[np.mean(np.linalg.norm(c.samples[:, j] - points[i, j], axis=-1))
                      for j in range(points.shape[1])] for i, c in enumerate(cases)])


def _ci95(fit):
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


def _describe(fitter, values, ci):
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


def calibrate_cases(recording, params, knobs=None):
    """
    Fit the body's stiffness laws on every marker of a static recording.

    ``knobs`` default to ``default_knobs``: the body's, or the EI/AE laws' for an arm
    without a body (a time series fitted on its holds).

    Returns (fitted params, report): parameters with 95 % intervals, in-sample and
    leave-one-case-out per-marker errors (``heldout``), per case, and the fold estimates.
    """
    started = time.perf_counter()
    knobs = default_knobs(params) if knobs is None else tuple(knobs)
    cases = static_cases(recording, params)
    arm = arm_params(params)
    names = marker_names(params)
    fitter = Fitter(params, cases, knobs)
    rows = np.arange(len(cases))
    before = predict_cases(params, fitter.tensions, fitter.directions)
    values, fit = fitter.fit_all()
    fitted = fitter.apply(values)
    inside = fitter.predict(values, rows)
    held, folds = fitter.heldout(values)
    body = arm_params(fitted).body
    result = {'ei_scale': arm_params(fitted).ei_scale,
              'ei_coefficients': list(fitted.ei.coefficients),
              'ae_coefficients': list(fitted.ae.coefficients)} if body is None else \
        {'youngs_modulus_pa': body.youngs_modulus, 'ei_scale': arm_params(fitted).ei_scale,
         'ei_law': list(body.ei_law), 'ae_law': list(body.ae_law)}
    report = {
        'kind': 'holds' if from_holds(recording) else 'static_cases',
        'cases': [c.name for c in cases],
        'markers': names,
        'knobs': list(knobs),
        'parameters': _describe(fitter, values, _ci95(fit)),
        'result': result,
        'start_error_m': marker_stats(names, cases, before, arm.length),
        'fitted_error_m': marker_stats(names, cases, inside, arm.length),
        'heldout_error_m': marker_stats(names, cases, held, arm.length),
        'heldout_per_case_m': {c.name: dict(zip(names, row.tolist()))
                               for c, row in zip(cases, case_errors(cases, held))},
        'fold_parameters': {k: (np.exp(folds[:, i]) if k in LOG_KNOBS
                                else folds[:, i]).tolist() for i, k in enumerate(knobs)},
        'solves': fitter.evaluations,
        'time_s': time.perf_counter() - started,
    }
    return fitted, report


def candidate_knobs(params, effects=None, holds=False):
    """
    Effects a static 3-D recording can test: per-tendon ones and the static catalog.

    ``holds``: the cases are holds of a time series (``HOLD_EFFECTS``); static cases add
    ``STATIC_ON_REQUEST`` when ``effects`` names them.
    """
    out = {e.parameter: _effect_knob(e) for e in tendon_effects(params, effects)}
    if effects is None or 'marker_mount' in effects:
        out.update({e.parameter: _effect_knob(e) for e in marker_effects(params)})
    offered = HOLD_EFFECTS if holds else \
        STATIC_EFFECTS + (STATIC_ON_REQUEST if effects is not None else ())
    for name in offered:
        if effects is None or name in effects:
            out.update(effect_knobs(EFFECTS[name], params))
    return out


def _paired(before, after, affected):
    """
    Per-case gain in the mean marker error: (mean gain, share improved, paired z, count).

    The gain is averaged over every case; the share and z over the ``affected`` cases, those
    whose held-out prediction the effect moves at all (a tendon's effect cannot move a case
    where that tendon is slack: counting those would score solver round-off).
    """
    gain = before.mean(axis=1) - after.mean(axis=1)
    moved = gain[affected]
    if moved.size < MIN_AFFECTED:
        return float(gain.mean()), 0.0, 0.0, int(moved.size)
    sd = moved.std(ddof=1)
    z = math.inf if sd == 0 and moved.mean() > 0 else \
        (moved.mean() / (sd / math.sqrt(moved.size)) if sd > 0 else 0.0)
    return float(gain.mean()), float(np.mean(moved > 0)), float(z), int(moved.size)


def _screen(fold_params, cases, group, table):
    """Held-out markers with only the knobs ``group`` fitted per fold, the stiffness fixed."""
    n = len(cases)
    points = np.full((n,) + cases[0].mean.shape, np.nan)
    for k in range(n):
        fitter = Fitter(fold_params[k], cases, group, table)
        values, _ = fitter.fit(np.array([i for i in range(n) if i != k]))
        points[k] = fitter.predict(values, [k])[0]
    return points


def _selected(chosen, groups, values, ci, start, table):
    """Return the selected effects at the last joint fit's values and 95 % intervals."""
    out = []
    for name in chosen:
        group = groups[name]
        out.append(_claimed(name, group, values[start:start + len(group)],
                            ci[start:start + len(group)] if ci else None, table)[0])
        start += len(group)
    return out


def discover_cases(recording, params, knobs=None, effects=None, max_effects=2):
    """
    Trace the held-out residual of a static recording to a missing effect.

    Every candidate is screened leave-one-case-out: fitted alone on the other cases, the
    stiffness ``knobs`` at that fold's calibration (fitted without the case too). The best
    is claimed when, held out, it lowers the mean marker error by more than ``CLAIM_M``,
    on ``CLAIM_FOLD_FRACTION`` of the cases it affects (at least ``MIN_AFFECTED``), with
    paired z >= ``CLAIM_Z`` over those (of the candidates that pass, the one with the
    largest gain is taken); then it is refitted jointly with the knobs, in every fold, for
    the after figures. Greedy: the claimed effect is kept and the others are screened
    again. ``knobs`` default to ``default_knobs``.
    """
    started = time.perf_counter()
    knobs = default_knobs(params) if knobs is None else tuple(knobs)
    cases = static_cases(recording, params)
    arm = arm_params(params)
    names = marker_names(params)
    table = candidate_knobs(params, effects, holds=from_holds(recording))
    groups = knob_groups(table)
    chosen, ci = [], None
    fitter = Fitter(params, cases, knobs)
    values, _ = fitter.fit_all()
    held, folds = fitter.heldout(values)
    start_held = held
    start_case = case_errors(cases, held)
    rounds = []
    while len(chosen) < max_effects:
        fold_params = [fitter.apply(v) for v in folds]
        # A held-out case whose solve fails scores the arm's length (it is not improved).
        reference = np.nan_to_num(case_errors(cases, held), nan=arm.length)
        trials = []
        for name, group in groups.items():
            if name in chosen:
                continue
            h = _screen(fold_params, cases, group, table)
            moved = ~(np.max(np.abs(h - held), axis=(1, 2)) <= MOVED_M)   # NaN: moved
            gain, share, z, count = _paired(
                reference, np.nan_to_num(case_errors(cases, h), nan=arm.length), moved)
            claim = bool(gain > CLAIM_M and share >= CLAIM_FOLD_FRACTION and z >= CLAIM_Z)
            trials.append({'effect': name, 'heldout_gain_m': gain, 'cases_improved': share,
                           'cases_affected': count, 'paired_z': z, 'claimed': claim,
                           'meaning': table[name][0] if len(group) == 1 else
                           EFFECTS[name].meaning,
                           'heldout_error_m': marker_stats(names, cases, h, arm.length)})
        if not trials:
            break
        rounds.append(trials)
        claimed = [t for t in trials if t['claimed']]
        if not claimed:
            break
        best = max(claimed, key=lambda t: t['heldout_gain_m'])
        chosen.append(best['effect'])
        group = groups[best['effect']]
        fitter = Fitter(params, cases, tuple(knobs) + sum((groups[c] for c in chosen), ()),
                        table)
        values, fit = fitter.fit(np.arange(len(cases)), np.concatenate(
            [values, [table[k][1] for k in group]]))
        held, folds = fitter.heldout(values)
        ci = _ci95(fit)
        entry, half = _claimed(best['effect'], group, values[-len(group):],
                               ci[-len(group):] if ci else None, table)
        best.update({k: v for k, v in entry.items() if k not in ('effect', 'meaning')})
        best['ci95_half_width'] = half
    updated = fitter.apply(values)
    inside = fitter.predict(values, np.arange(len(cases)))
    report = {
        'kind': 'holds' if from_holds(recording) else 'static_cases',
        'cases': [c.name for c in cases],
        'markers': names,
        'knobs': list(knobs),
        'selected_effects': _selected(chosen, groups, values, ci, len(knobs), table),
        'rounds': rounds,
        'before_heldout_error_m': marker_stats(names, cases, start_held, arm.length),
        'after_heldout_error_m': marker_stats(names, cases, held, arm.length),
        'after_fitted_error_m': marker_stats(names, cases, inside, arm.length),
        'before_heldout_per_case_m': {c.name: dict(zip(names, row.tolist()))
                                      for c, row in zip(cases, start_case)},
        'after_heldout_per_case_m': {c.name: dict(zip(names, row.tolist()))
                                     for c, row in zip(cases, case_errors(cases, held))},
        'explained': bool(chosen),
        'time_s': time.perf_counter() - started,
    }
    return updated, report
