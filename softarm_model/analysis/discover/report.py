"""Discovery stage 5: the report of a run (selected effects, candidates, replay figures)."""
from dataclasses import dataclass

import numpy as np

from softarm_model.analysis import replay
from softarm_model.analysis.discover.rules import GRID_POINTS, mse3, rmse
from softarm_model.model import EFFECTS
from softarm_model.model.effects import catalog, label, parts_of, quantity


def _meaning(part):
    return EFFECTS[part.name].meaning if part.name in EFFECTS else part.meaning


def effect_entries(fit, names=None):
    """One entry per effect of ``fit`` (or of the labels ``names``), each with intervals."""
    out = {}
    for j, part in enumerate(fit.effects):
        key = label(part)
        if names is not None and key not in names:
            continue
        entry = out.get(key)
        if entry is None:
            entry = out[key] = {'name': part.name}
            if getattr(part, 'tendon', None):
                entry['tendon'] = part.tendon
            entry.update({'parameters': {}, 'ci95': {}, 'se': {}, 'bounds': {},
                          'at_bound': False, 'near_bound': [], 'meaning': _meaning(part)})
        name = quantity(part)
        entry['parameters'][name] = float(fit.values[j])
        entry['ci95'][name] = [float(v) for v in fit.ci[j]]
        entry['se'][name] = float(fit.se[j])
        entry['bounds'][name] = [float(v) for v in part.bounds]
        if fit.at_bound[j]:
            entry['near_bound'].append(name)
            entry['at_bound'] = entry['at_bound'] or fit.at_bound[j] == 'at'
    for entry in out.values():
        if entry['near_bound']:
            entry['bound_note'] = (
                f'{", ".join(entry["near_bound"])} at or near its search bound: the effect is '
                'probably standing in for something else and its interval means little')
    return list(out.values())


def candidate_entry(entry, base_rmse, params):
    """Return the report entry of one candidate fit (or of an unidentifiable one)."""
    effect = entry['effect']
    out = {'name': effect.name}
    if getattr(effect, 'tendon', None):
        out['tendon'] = effect.tendon
    out.update(identifiable=entry['identifiable'], sensitivity_m=entry['sensitivity_m'])
    parts = parts_of(effect, params)
    if 'screened_rms_m' in entry:
        out.update(parameters={quantity(p): None for p in parts}, heldout_rmse_m=base_rmse,
                   score=None, claimable=False, screened_rms_m=entry['screened_rms_m'],
                   note='screened out: its coarse fit removes '
                        f'{entry["screened_rms_m"] * 1e3:.3f} mm RMS in sample, less than '
                        'half of what a claim needs, so it is not fitted on held-out blocks')
        return out
    if not entry['identifiable']:
        steps = ', '.join(f'{quantity(p)} by {(p.bounds[1] - p.bounds[0]) / (GRID_POINTS - 1):g}'
                          for p in parts)
        out.update(parameters={quantity(p): None for p in parts},
                   heldout_rmse_m=base_rmse, score=None, claimable=False,
                   note='unidentifiable: for these data the predictions do not move when '
                        f'{steps} either side of its current value, so it is not fitted')
        return out
    fit, ev = entry['fit'], entry['evidence']
    own, = effect_entries(fit, {label(effect)})
    out.update({'parameters': own['parameters'], 'ci95': own['ci95'],
                'near_bound': own['near_bound'],
                'model_parameters': {entry_label(e): e['parameters']
                                     for e in effect_entries(fit)},
                'heldout_rmse_m': rmse(ev['heldout_mse']), 'score': ev['score'],
                'removed_rms_m': ev['removed_rms_m'], 'needed_rms_m': ev['needed_rms_m'],
                'folds_improved': ev['folds_improved'], 'folds': ev['folds'],
                'paired_z': ev['paired_z'], 'delta_bic': ev['delta_bic'],
                'checks': ev['checks'], 'claimable': ev['claimable'],
                'at_bound': any(b == 'at' for b in fit.at_bound), 'model': fit.names,
                'fold_values': {quantity(e): [float(v) for v in fit.fold_values[:, j]]
                                for j, e in enumerate(fit.effects)
                                if label(e) == label(effect)}})
    if 'confounded_with' in entry:
        out['confounded_with'] = entry['confounded_with']
    if entry.get('selected'):
        out['selected'] = True
    if 'ambiguous_with' in entry:
        out['ambiguous_with'] = [{k: v for k, v in a.items() if k != 'entry'}
                                 for a in entry['ambiguous_with']]
    return out


def entry_label(entry):
    """Return the label of a report entry: ``tendon_bias.tendon_2`` for per-tendon ones."""
    return f"{entry['name']}.{entry['tendon']}" if entry.get('tendon') else entry['name']


@dataclass(frozen=True)
class Scores:
    """Residual figures of one model: in-sample and held-out RMSE, max [m]."""

    rmse_m: float
    max_m: float
    heldout_rmse_m: float
    rmse_percent_of_length: float


@dataclass(frozen=True)
class SelectedEffect:
    """One claimed effect: its parameters with 95 % intervals, errors and search bounds."""

    name: str
    parameters: dict             # parameter -> value
    ci95: dict                   # parameter -> [lo, hi]
    se: dict
    bounds: dict
    at_bound: bool
    near_bound: list
    meaning: str
    bound_note: str = None
    tendon: str = None           # the tendon of a per-tendon effect


def build_report(recording, params, updated, samples, noise, base_resid, after_resid,
                 after_heldout, base_diag, after_diag, stages, chosen, job):
    """Return (baseline Scores, after Scores, selected effects, details of the run)."""
    base_rmse = rmse(mse3(base_resid))
    final = chosen[-1] if chosen else None
    selected = tuple(SelectedEffect(**e) for e in effect_entries(final)) if final else ()
    stage_reports = [[candidate_entry(e, base_rmse if i == 0 else None, params)
                      for e in entries]
                     for i, entries in enumerate(stages)]
    length = params.length
    after_heldout = rmse(mse3(after_heldout))
    baseline = Scores(base_rmse, float(np.max(np.linalg.norm(base_resid, axis=1))), base_rmse,
                      100 * base_rmse / length)
    after = Scores(rmse(mse3(after_resid)),
                   float(np.nanmax(np.linalg.norm(after_resid, axis=1))), after_heldout,
                   100 * after_heldout / length)
    details = {
        'synthetic': bool(recording.synthetic or recording.metadata.get('synthetic', False)),
        'description': recording.description,
        'length_m': params.length,
        'samples': int(samples.size),
        'holds': int(samples.n_holds), 'folds': int(job.blocks.max() + 1),
        'jackknife_groups': int(job.groups.max() + 1),
        'fit_tension_denoising': job.denoise_info,
        'noise': noise,
        'candidates': stage_reports[0] if stage_reports else [],
        'later_stages': stage_reports[1:],
        'diagnostics': {'baseline': base_diag, 'after': after_diag},
        'params_changed': {_changed_key(c): [float(c.value(params)), float(c.value(updated))]
                           for e in catalog(params) for c in parts_of(e, params)
                           if c.value(params) != c.value(updated)},
        'evaluations': job.evaluations,
    }
    return baseline, after, selected, details


def _changed_key(part):
    return part.parameter if getattr(part, 'tendon', None) else part.field


def replay_figures(job, params, updated, dropped):
    """RMSE with the tensions as recorded (what ``softarm replay`` reports), before/after."""
    out = {'note': 'predictions from the raw measured tensions, as softarm replay makes them; '
                   'the analysis above uses denoised tensions (errors in variables)',
           'dropped_samples': dropped}
    measured = job.recording.tip_quaternion
    for name, p in (('baseline', params), ('after', updated)):
        resid, _, prediction = job.raw.run(p)
        out[f'{name}_rmse_m'] = rmse(mse3(resid))
        if prediction.quaternion is not None and measured is not None:
            # A 3-D tracker's orientation, scored (the fits use the positions).
            angle = replay.rotation_errors(measured[job.index], prediction.quaternion)
            angle = angle[np.isfinite(angle)]
            out[f'{name}_orientation_rms_deg'] = \
                float(np.degrees(np.sqrt(np.mean(angle ** 2)))) if angle.size else None
    return out


def marker_figures(recording, params, updated):
    """Shape error at the markers (``analysis.replay.predict_markers``), baseline and after."""
    if recording.markers is None or recording.marker_stamps is None or \
            not recording.markers.shape[0]:
        return None
    out = {}
    for name, p in (('baseline', params), ('after', updated)):
        arc, points, _ = replay.predict_markers(p, recording)
        out.update(markers=int(arc.size), arc_positions_m=arc.tolist())
        out[name] = replay.shape_stats(recording.markers, points, params.length)
    return out
