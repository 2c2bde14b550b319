"""Trace the held-out residual of static cases to the catalog effect the model lacks."""
import math
import time

import numpy as np

from softarm_model.analysis.cases.data import from_holds, marker_names, rejected, \
    sessions_of, static_cases
from softarm_model.analysis.cases.fitting import case_errors, ci95_half_widths, Fitter, \
    marker_stats
from softarm_model.analysis.cases.knobs import candidate_knobs, default_knobs, effect_of, \
    knob_groups, knob_session
from softarm_model.model.effects import arm_params, EFFECTS, MarkerEffect

CLAIM_M = 0.25e-3           # held-out mean marker error an effect must remove [m]
CLAIM_FOLD_FRACTION = 0.75  # share of held-out cases that must improve (discover.py's rule)
CLAIM_Z = 1.5               # paired z over the cases: the gain is not one case's
MIN_AFFECTED = 3            # cases an effect must move to be judged (share and z)
MOVED_M = 1e-6              # a held-out prediction moved by more than this is affected [m]


def _session(group, table):
    """Return {'session': name} for a per-session candidate, {} for a shared one."""
    session = knob_session(table[group[0]])
    return {} if session is None else {'session': session}


def _claimed(name, group, values, ci, table):
    """Return the selected-effect entry of a candidate: one estimate, or one per parameter."""
    half = list(ci) if ci else [None] * len(group)
    if len(group) == 1:
        return {'effect': name, 'estimate': float(values[0]), 'meaning': table[name][0],
                **_session(group, table)}, half[0]
    keys = [k.split('.')[1] for k in group]
    ci95 = {k: None if h is None else [float(v - h), float(v + h)]
            for k, v, h in zip(keys, values, half)}
    return {'effect': name, 'parameters': dict(zip(keys, map(float, values))), 'ci95': ci95,
            'meaning': EFFECTS[effect_of(name)].meaning, **_session(group, table)}, None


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


def _screen(params, fold_fixed, cases, group, table, only=None):
    """Held-out markers with only the knobs ``group`` fitted per fold, the stiffness fixed."""
    n = len(cases)
    points = np.full((n,) + cases[0].mean.shape, np.nan)
    for k in range(n) if only is None else (only,):
        fitter = Fitter(params, cases, group, table, fixed=fold_fixed[k])
        rows = np.array([i for i in range(n) if i != k])
        values, _ = fitter.fit(rows)
        points[k] = fitter.predict(values, [k])[0]
    return points


MOUNT_STEP_M = 1e-3        # the step that gives a marker mount's exact linear column [m]


def _mount_item(table, name):
    """Return the ``MarkerEffect`` behind knob ``name``, or None for any other knob."""
    effect = getattr(table[name][3], '__self__', None)
    return effect if isinstance(effect, MarkerEffect) else None


def _screen_mounts(params, fold_fixed, cases, names, table):
    """
    Held-out markers of every marker-mount candidate ``names`` at once: {name: points}.

    A mount moves its own marker along that section's axis, linearly, and no other point:
    per fold, one prediction at the start and one with every mount stepped give each
    candidate's exact column, and its bounded 1-D least squares over the fold's cases is
    solved in closed form (the iterative fit of ``_screen`` would reach the same optimum
    with many more solves).
    """
    n = len(cases)
    shape = (n,) + cases[0].mean.shape
    out = {name: np.full(shape, np.nan) for name in names}
    markers = [m.name for m in arm_params(params).markers]
    for k in range(n):
        fitter = Fitter(params, cases, tuple(names), table, fixed=fold_fixed[k])
        x0 = fitter.start()
        every = np.arange(n)
        base = fitter.predict(x0, every)
        stepped = fitter.predict(x0 + MOUNT_STEP_M, every)
        rows = np.array([i for i in range(n) if i != k])
        for j, name in enumerate(names):
            column = np.zeros(shape)
            session = fitter.session_of(name)
            where = every if session is None else fitter.rows_of[session]
            at = markers.index(_mount_item(table, name).marker)
            column[where, at] = (stepped[where, at] - base[where, at]) / MOUNT_STEP_M
            a = column[rows].ravel()
            r = (fitter.means - base)[rows].ravel()
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(r))):
                out[name][k] = _screen(params, [fold_fixed[k]] * n, cases, (name,),
                                       table, only=k)[k]
                continue
            lo, hi = table[name][2]
            norm = float(a @ a)
            delta = 0.0 if norm == 0.0 else \
                float(np.clip((a @ r) / norm, lo - x0[j], hi - x0[j]))
            out[name][k] = base[k] + column[k] * delta
    return out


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

    Cases from two or more sessions (metadata case ``session``): the measurement-side
    effects are candidates per session (``candidate_knobs``), judged on the cases they
    move; the returned params carry the last session's (``report['params_session']``).
    """
    started = time.perf_counter()
    knobs = default_knobs(params) if knobs is None else tuple(knobs)
    cases = static_cases(recording, params)
    arm = arm_params(params)
    names = marker_names(params)
    sessions = sessions_of(cases)
    table = candidate_knobs(params, effects, holds=from_holds(recording), sessions=sessions)
    groups = knob_groups(table)
    chosen, ci = [], None
    fitter = Fitter(params, cases, knobs)
    values, _ = fitter.fit_all()
    held, folds = fitter.heldout(values)
    start_held = held
    start_case = case_errors(cases, held)
    rounds = []
    while len(chosen) < max_effects:
        fold_fixed = [dict(zip(fitter.knobs, v)) for v in folds]
        # A held-out case whose solve fails scores the arm's length (it is not improved).
        reference = np.nan_to_num(case_errors(cases, held), nan=arm.length)
        trials = []
        mounts = [name for name, group in groups.items() if name not in chosen and
                  len(group) == 1 and _mount_item(table, name) is not None]
        screened = _screen_mounts(params, fold_fixed, cases, mounts, table) if mounts else {}
        for name, group in groups.items():
            if name in chosen:
                continue
            h = screened[name] if name in screened else \
                _screen(params, fold_fixed, cases, group, table)
            moved = ~(np.max(np.abs(h - held), axis=(1, 2)) <= MOVED_M)   # NaN: moved
            gain, share, z, count = _paired(
                reference, np.nan_to_num(case_errors(cases, h), nan=arm.length), moved)
            claim = bool(gain > CLAIM_M and share >= CLAIM_FOLD_FRACTION and z >= CLAIM_Z)
            trials.append({'effect': name, 'heldout_gain_m': gain, 'cases_improved': share,
                           'cases_affected': count, 'paired_z': z, 'claimed': claim,
                           'meaning': table[name][0] if len(group) == 1 else
                           EFFECTS[effect_of(name)].meaning, **_session(group, table),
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
        ci = ci95_half_widths(fit)
        entry, half = _claimed(best['effect'], group, values[-len(group):],
                               ci[-len(group):] if ci else None, table)
        best.update({k: v for k, v in entry.items() if k not in ('effect', 'meaning')})
        best['ci95_half_width'] = half
    updated = fitter.params_for(values)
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
        'sessions': {str(s): [c.name for c in cases if c.session == s] for s in sessions}
        if len(sessions) > 1 else None,
        'params_session': fitter.last_session if len(sessions) > 1 else None,
        'rejected': rejected(cases),
        'time_s': time.perf_counter() - started,
    }
    return updated, report
