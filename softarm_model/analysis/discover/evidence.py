"""Discovery stage 3: held-out comparison, the claim rule, ambiguity and confounding."""
import math

import numpy as np

from softarm_model.analysis import residuals as res
from softarm_model.analysis.discover.rules import AMBIGUOUS_Z, CLAIM_EXCESS_FRACTION, \
    CLAIM_FLOOR_FRACTION, CLAIM_FOLD_FRACTION, CLAIM_M, CLAIM_Z, CONFOUNDED_COS, \
    DELAY_EQUIVALENT_FRACTION, penalised_sse


def compare(ref_heldout, ref_resid, fit_heldout, fit_resid, samples, blocks, floor_m,
            n_new=1, axes=2):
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
    sse_ref, sse_fit = penalised_sse(ref_resid, axes), penalised_sse(fit_resid, axes)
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


def ambiguous(best, claimable, samples, floor_m):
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
        equivalent = delay_equivalent(best, other)
        if z < AMBIGUOUS_Z or worse < material or equivalent:
            entry = {'name': other['name'], 'model': other['fit'].names,
                     'paired_z': float(z), 'worse_rms_m': worse, 'entry': other}
            if equivalent:
                entry['delay_equivalent'] = True
            out.append(entry)
    return out


def delay_equivalent(a, b):
    """
    Return True for a lag (``history``) and a delay (``clock``) fitted to the same time.

    A first-order lag of time constant tau is a delay tau to first order in tau times the
    frequency (1 / (1 + i w tau) ~ exp(-i w tau)): on a recording without content near
    1 / tau the two explain the data alike. The paired test then credits the lag with a
    smoothing of the measured tension noise that no physics causes, so its z means little.
    """
    kinds = {a['effect'].kind, b['effect'].kind}
    if kinds != {'history', 'clock'} or len(a['fit'].values) != len(b['fit'].values):
        return False
    va, vb = abs(float(a['fit'].values[-1])), abs(float(b['fit'].values[-1]))
    return max(va, vb) > 0 and abs(va - vb) <= DELAY_EQUIVALENT_FRACTION * max(va, vb)


def attach_confounding(entries):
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
