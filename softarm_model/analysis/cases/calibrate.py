"""Calibrate the stiffness of a 3-D arm on every marker of its static cases."""
import time

import numpy as np

from softarm_model.analysis.cases.data import from_holds, marker_names, predict_cases, \
    rejected, sessions_of, static_cases
from softarm_model.analysis.cases.fitting import case_errors, ci95_half_widths, \
    describe_knobs, Fitter, marker_stats
from softarm_model.analysis.cases.knobs import default_knobs, LOG_KNOBS
from softarm_model.model.effects import arm_params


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
    fitted = fitter.params_for(values)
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
        'sessions': {str(s): [c.name for c in cases if c.session == s]
                     for s in sessions_of(cases)} if len(sessions_of(cases)) > 1 else None,
        'markers': names,
        'knobs': list(knobs),
        'parameters': describe_knobs(fitter, values, ci95_half_widths(fit)),
        'result': result,
        'start_error_m': marker_stats(names, cases, before, arm.length),
        'fitted_error_m': marker_stats(names, cases, inside, arm.length),
        'heldout_error_m': marker_stats(names, cases, held, arm.length),
        'heldout_per_case_m': {c.name: dict(zip(names, row.tolist()))
                               for c, row in zip(cases, case_errors(cases, held))},
        'fold_parameters': {k: (np.exp(folds[:, i]) if k in LOG_KNOBS
                                else folds[:, i]).tolist() for i, k in enumerate(knobs)},
        'solves': fitter.evaluations,
        'rejected': rejected(cases),
        'time_s': time.perf_counter() - started,
    }
    return fitted, report
