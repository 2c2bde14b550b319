"""Discovery: the stages run in order (docs/discover.md)."""
from dataclasses import dataclass
import time

import numpy as np

from softarm_model.analysis import residuals as res, robust
from softarm_model.analysis.discover.evidence import ambiguous, attach_confounding, compare
from softarm_model.analysis.discover.fitting import Discoverer
from softarm_model.analysis.discover.predictor import with_effects
from softarm_model.analysis.discover.report import build_report, marker_figures, \
    replay_figures, Scores
from softarm_model.analysis.discover.rules import BEAM, CLAIM_FLOOR_FRACTION, CLAIM_M, mse3, \
    SCREEN_FRACTION, UNIDENTIFIABLE_M
from softarm_model.analysis.discover.verdict import indistinguishable, judge, Judgement, \
    orientation_measured, stand_in
from softarm_model.analysis.holds import find_holds
from softarm_model.model import ArmParams
from softarm_model.model.effects import catalog, label, parts_of


@dataclass(frozen=True)
class Baseline:
    """Stage 1 of a run: the model as given, on the samples the robust rule keeps."""

    resid: np.ndarray           # (n, 3) measured minus predicted
    phi: np.ndarray             # (n,) tip-angle residual, None when not measured
    prediction: object          # analysis.recording.Prediction
    screen: object              # analysis.robust.Screen of the tracker samples
    dropped: int                # samples not predicted (no solve, outside the tensions)
    samples: object             # residuals.Samples: holds, ramps, directions
    noise: dict                 # residuals.noise_floor
    phi_measured: bool


def score_baseline(job, recording, params, folds, tracker_noise):
    """
    Score ``params`` on every usable sample; fix the samples, the floor and the blocks.

    Tracker faults are screened out (analysis.robust) and the samples the model cannot
    predict are dropped; ``job`` (a ``Discoverer``) then analyses the rest.
    """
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
    # The planar tip angle; a 3-D tracker's orientation is scored in the report (replay).
    phi_measured = job.axes == 2 and orientation_measured(recording.tip_phi[job.index])
    base_phi = base_phi if phi_measured else None
    noise = res.noise_floor(base_resid, samples, base_phi, assumed_m=tracker_noise)
    job.prepare(samples, folds)
    return Baseline(base_resid, base_phi, base_pred, screen, dropped, samples, noise,
                    phi_measured)


@dataclass(frozen=True)
class Discovery:
    """Outcome of ``discover``: the verdict, the figures, the updated params, plot arrays."""

    judgement: Judgement         # the verdict and its evidence
    baseline_scores: Scores
    after_scores: Scores
    selected_effects: tuple      # SelectedEffect, in the order claimed
    noise_floor_m: float         # None when the data hold no replicates
    details: dict                # candidates, diagnostics, noise, replay and marker figures
    params: ArmParams            # the input params with the selected effects on
    stamps: np.ndarray           # analysed tracker stamps (n,)
    measured: np.ndarray         # (n, 3) tracker positions
    baseline: np.ndarray         # (n, 3) baseline predictions
    after: np.ndarray            # (n, 3) predictions with the selected effects
    samples: res.Samples

    @property
    def verdict(self):
        """Return the ``Verdict``."""
        return self.judgement.verdict


def discover(recording, params=None, *, folds=5, max_effects=2, tracker_noise=None,
             effects=None):
    """
    Find the catalog effects a recording needs; return a ``Discovery``.

    ``params``: the model to test (default: paper values). ``folds``: time blocks for
    held-out scoring (recordings with few holds use leave-one-hold-out). ``max_effects``:
    how many effects may be claimed. ``tracker_noise``: per-axis tracker sigma [m] used only
    when the data hold no replicate samples to estimate the noise from. ``effects``: names
    to consider (default: the whole catalog, ``EFFECTS``; old spellings are read).
    """
    started = time.perf_counter()
    params = params or ArmParams()
    candidates = catalog(params, effects)
    if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
        raise ValueError(f'folds must be an integer >= 2, got {folds!r}')
    if isinstance(max_effects, bool) or not isinstance(max_effects, int) or max_effects < 0:
        raise ValueError(f'max_effects must be an integer >= 0, got {max_effects!r}')
    job = Discoverer(recording, params, tracker_noise)

    # 1. Baseline and the samples' context; tracker faults out (analysis.robust).
    first = score_baseline(job, recording, params, folds, tracker_noise)
    base_resid, base_phi, samples, noise = first.resid, first.phi, first.samples, first.noise
    phi_measured, floor = first.phi_measured, noise['floor_m']

    # 2-4. Candidates, one effect at a time, each stage against the model it extends. When
    # the best of a stage is ambiguous, the next stage also extends its near-equals.
    stages, parents, final_entry = [], [None], None
    # 3-D: a candidate whose coarse fit removes less than this is not fitted on the blocks.
    screen_m = SCREEN_FRACTION * max(CLAIM_M, CLAIM_FLOOR_FRACTION * (floor or 0.0))
    for stage in range(max(max_effects, 1)):
        entries, seen = [], set()
        for parent in parents:
            current = parent['fit'] if parent else None
            base = with_effects(params, current.effects, current.values) if current else params
            ref_heldout = current.heldout if current else base_resid
            ref_resid = current.resid if current else base_resid
            for effect in candidates:
                parts = parts_of(effect, params)
                model = (current.effects if current else []) + list(parts)
                key = frozenset(label(e) for e in model)
                if (current and label(effect) in current.names) or key in seen:
                    continue
                seen.add(key)
                if len(parts) == 1:
                    value, sensitivity, coarse = job.scalar_fit(base, parts[0])
                    value = [value]
                else:
                    value, sensitivity, coarse = job.multi_start(
                        base, effect, ref_resid if job.axes == 3 else None)
                entry = {'name': effect.name, 'effect': effect, 'parent': parent,
                         'sensitivity_m': sensitivity}
                if sensitivity < UNIDENTIFIABLE_M:
                    entry.update(identifiable=False, fit=None, evidence=None)
                    entries.append(entry)
                    continue
                if job.axes == 3:
                    removed = job.coarse_gain(ref_resid, coarse)
                    if removed < screen_m:
                        entry.update(identifiable=True, fit=None, evidence=None,
                                     screened_rms_m=removed)
                        entries.append(entry)
                        continue
                start = list(current.values if current else []) + list(value)
                fit = job.fit(model, start, sensitivity)
                entry.update(identifiable=True, fit=fit,
                             evidence=compare(ref_heldout, ref_resid, fit.heldout, fit.resid,
                                              samples, job.blocks, floor, axes=job.axes))
                entries.append(entry)
        stages.append(entries)
        claimable = [e for e in entries if e['evidence'] and e['evidence']['claimable']]
        if not claimable or not max_effects:
            break
        best = min(claimable, key=lambda e: e['evidence']['heldout_mse'])
        best['ambiguous_with'] = ambiguous(best, claimable, samples, floor)
        final_entry = best
        if len(best['fit'].names) >= max_effects:
            break
        # A further effect is credited with at most the excess that is left; if that is
        # below the claim threshold already, no candidate can pass.
        if floor is not None and mse3(best['fit'].heldout) - floor ** 2 < \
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
    attach_confounding(stages[0])

    # 5. The final model, replayed on all samples.
    final = chosen[-1] if chosen else None
    updated = with_effects(params, final.effects, final.values) if final else params
    after_resid = final.resid if final else base_resid
    after_phi = (final.phi if final else base_phi) if phi_measured else None
    after_heldout = final.heldout if final else base_resid

    # 6. Verdict.
    base_diag = res.diagnose(base_resid, samples, noise, base_phi)
    after_diag = res.diagnose(after_resid, samples, noise, after_phi)
    judgement = judge(after_heldout, noise, after_diag)
    if final is not None and not judgement.explained:
        judgement = stand_in(judgement, final.names)
    if final is not None:
        judgement = indistinguishable(judgement, final.names,
                                      final_entry.get('ambiguous_with') or [])
    baseline, after, selected, details = build_report(
        recording, params, updated, samples, noise, base_resid, after_resid, after_heldout,
        base_diag, after_diag, stages, chosen, job)
    details['markers'] = marker_figures(job.denoised, params, updated)
    details['replay'] = replay_figures(job, params, updated, first.dropped)
    details['tracker_faults'] = first.screen.summary()
    details['rejected'] = robust.account_rejections(first.screen)
    details['seconds'] = time.perf_counter() - started
    return Discovery(judgement=judgement, baseline_scores=baseline, after_scores=after,
                     selected_effects=selected, noise_floor_m=floor, details=details,
                     params=updated, stamps=job.model.stamps, measured=job.model.measured,
                     baseline=job.model.measured - base_resid,
                     after=job.model.measured - after_resid, samples=samples)
