"""Calibration stage 4: held-out tip errors, leave one trial out (the replay metric)."""

import numpy as np

from softarm_model.analysis import replay as replay_stats
from softarm_model.analysis.calibrate.common import CalibrationError, LEVEL_GAP_N
from softarm_model.analysis.calibrate.laws import fit_joint, fit_two_stage
from softarm_model.analysis.recording import predict


def error_stats(errors):
    """Replay's statistics {mean, rms, p95, max} of tip distances [m], plus ``samples``."""
    errors = np.asarray(errors, dtype=float)
    return {**replay_stats.error_stats(errors), 'samples': int(np.isfinite(errors).sum())}


def sample_errors(params, recording, index=None, keep_nan=False):
    """
    Tip distances of the tracker samples (the replay metric, through ``predict``).

    ``index`` restricts to those tracker samples (sorted). Samples the model cannot predict
    are dropped, or NaN with ``keep_nan``.
    """
    rec = recording
    if index is not None:
        mask = np.zeros(recording.tracker_stamps.size, bool)
        mask[index] = True
        rec = recording.subset(mask)
    prediction = predict(params, rec)
    errors = replay_stats.tip_errors(rec.tip, prediction.sensor)
    return errors if keep_nan else errors[prediction.valid]


def fit_laws(params, trials, trial_fits, ei_degree, ae_degree, method):
    ei, ae = fit_two_stage(trials, trial_fits, ei_degree, ae_degree)
    if method == 'joint':
        ei, ae = fit_joint(params, trials, (ei, ae))
    return ei, ae


def inside(trial, others):
    """Tell whether both drives of ``trial`` lie within those of ``others``."""
    return all(min(getattr(o, d) for o in others) - LEVEL_GAP_N <= getattr(trial, d) <=
               max(getattr(o, d) for o in others) + LEVEL_GAP_N for d in ('bend', 'axial'))


def heldout_errors(recordings, base, trials, trial_fits, ei_degree, ae_degree, method):
    """
    Leave-one-trial-out tip errors before (base params) and after calibration.

    A trial outside the tension range of the others tests extrapolation, which the
    calibrated range already warns about; those are summarised apart.
    """
    per_trial, after, skipped, kept = [], {}, [], []
    for k, trial in enumerate(trials):
        rest = [i for i in range(len(trials)) if i != k]
        try:
            ei, ae = fit_laws(base, [trials[i] for i in rest], [trial_fits[i] for i in rest],
                              ei_degree, ae_degree, method)
            loo = base.replace(ei=ei.law, ae=ae.law)
        except (CalibrationError, np.linalg.LinAlgError) as err:
            per_trial.append({'before_rms_m': None, 'after_rms_m': None, 'reason': str(err)})
            skipped.append(k)
            continue
        errors = sample_errors(loo, recordings[trial.recording], trial.tracker_index,
                               keep_nan=True)
        if not np.all(np.isfinite(errors)):
            per_trial.append({'before_rms_m': None, 'after_rms_m': None,
                              'reason': 'the laws fitted without this trial do not solve at '
                                        'its tensions (a stiffness <= 0 there)'})
            skipped.append(k)
            continue
        after[k] = errors
        kept.append(k)
        per_trial.append({'extrapolated': not inside(trial, [trials[i] for i in rest])})
    if not kept:
        raise CalibrationError('no trial could be held out: every leave-one-out fit lacked '
                               'enough tension levels; record more holds')
    before = {}
    for number, rec in enumerate(recordings):
        mine = [k for k in kept if trials[k].recording == number]
        if not mine:
            continue
        index = np.sort(np.concatenate([trials[k].tracker_index for k in mine]))
        errors = np.full(rec.tracker_stamps.size, np.nan)
        errors[index] = sample_errors(base, rec, index, keep_nan=True)
        for k in mine:
            before[k] = errors[trials[k].tracker_index]
    for k in kept:
        per_trial[k].update(before_rms_m=error_stats(before[k])['rms'],
                            after_rms_m=error_stats(after[k])['rms'])
    inner = [k for k in kept if not per_trial[k]['extrapolated']]
    outer = [k for k in kept if per_trial[k]['extrapolated']]
    if not inner:
        raise CalibrationError('every trial lies at the edge of the tension range, so none '
                               'can be held out within it; record holds between the extremes')
    floor_sq = np.concatenate([np.full(trials[k].samples, np.sum(trials[k].noise ** 2))
                               for k in inner])

    def pooled(errors, ks):
        return error_stats(np.concatenate([errors[k] for k in ks]) if ks else [])

    return {'scheme': 'leave-one-trial-out, trials inside the range of the others',
            'trials': len(inner), 'skipped_trials': skipped,
            'before': pooled(before, inner), 'after': pooled(after, inner),
            'noise_floor_m': float(np.sqrt(np.mean(floor_sq))),
            'extrapolation': {'trials': outer, 'before': pooled(before, outer),
                              'after': pooled(after, outer)},
            'per_trial': per_trial}
