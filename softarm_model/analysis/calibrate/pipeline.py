"""Calibration: the stages run in order; the typed result."""
from dataclasses import dataclass

import numpy as np

from softarm_model.analysis import robust
from softarm_model.analysis.calibrate.common import CalibrationError, law_degree, METHODS
from softarm_model.analysis.calibrate.heldout import error_stats, fit_laws, heldout_errors, \
    sample_errors
from softarm_model.analysis.calibrate.laws import check_positive, count_levels, LawFit
from softarm_model.analysis.calibrate.trial_fit import fit_trial
from softarm_model.analysis.calibrate.trials import trials_from_recordings


@dataclass(frozen=True)
class Calibration:
    """Everything ``calibrate`` found: trials, fits, laws, calibrated params, held-out errors."""

    method: str
    params: object            # calibrated ArmParams
    base: object              # ArmParams before calibration
    trials: list
    trial_fits: list
    ei: LawFit
    ae: LawFit
    heldout: dict
    in_sample: list           # per recording {'before': stats, 'after': stats}
    skipped: list
    warnings: list
    synthetic: bool


def calibrate(recordings, params, ei_law='linear', ae_law=5, method='two-stage',
              hold_options=None, marker_arc=None, outlier_sigma=robust.OUTLIER_K,
              tracker_sigma=None,
              tension_sigma=0.0, poor_rel=0.15, names=None):
    """
    Calibrate the EI and AE laws from the static holds of ``recordings``.

    ``params`` supplies every other parameter (kept) and the starting laws (the "before").
    Raises CalibrationError when the data cannot support the calibration.
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {METHODS}, got {method!r}')
    ei_degree, ae_degree = law_degree(ei_law), law_degree(ae_law)
    if not recordings:
        raise CalibrationError('no recordings given')
    trials, skipped = trials_from_recordings(recordings, params, hold_options, outlier_sigma,
                                             marker_arc=marker_arc,
                                             tracker_sigma=tracker_sigma, names=names)
    found = len(trials) + len(skipped)
    if not trials:
        raise CalibrationError(
            f'no usable static holds: found {found} holds'
            + (' but none has tracker samples (does the tracker stream overlap the tension '
               'stream?)' if found else ' (tensions never stay steady; check --hold-window '
               'and --hold-tolerance)'))
    need = max(ei_degree, ae_degree) + 2
    if len(trials) < need:
        raise CalibrationError(
            f'{len(trials)} usable static holds; EI degree {ei_degree} and AE degree '
            f'{ae_degree} with one trial held out need at least {need}')
    for drive in ('bend', 'axial'):
        if count_levels([getattr(t, drive) for t in trials]) < 2:
            label = {'bend': '|T1 - T2|', 'axial': 'T1 + T2'}[drive]
            raise CalibrationError(
                f'all {len(trials)} holds are at one {label} level '
                f'({np.mean([getattr(t, drive) for t in trials]):.3g} N); calibration needs '
                'holds at two or more tension levels')
    trial_fits = [fit_trial(params, t, tension_sigma, poor_rel) for t in trials]
    ei, ae = fit_laws(params, trials, trial_fits, ei_degree, ae_degree, method)
    for fit in (ei, ae):
        check_positive(fit)
    calibrated = params.replace(ei=ei.law, ae=ae.law)
    heldout = heldout_errors(recordings, params, trials, trial_fits, ei_degree, ae_degree, method)
    in_sample = [{'before': error_stats(sample_errors(params, rec)),
                  'after': error_stats(sample_errors(calibrated, rec))} for rec in recordings]
    warnings = list(ei.warnings) + list(ae.warnings)
    poor = [i for i, f in enumerate(trial_fits) if f.poorly_determined]
    if poor:
        warnings.append(f'{len(poor)} of {len(trials)} trials poorly determined: '
                        + ', '.join(f'#{i} ({"; ".join(trial_fits[i].poorly_determined)})'
                                    for i in poor))
    return Calibration(method=method, params=calibrated, base=params, trials=trials,
                       trial_fits=trial_fits, ei=ei, ae=ae, heldout=heldout,
                       in_sample=in_sample, skipped=skipped, warnings=warnings,
                       synthetic=all(r.synthetic for r in recordings))
