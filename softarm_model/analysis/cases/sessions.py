"""Cross-session held-out figures: calibrate and discover on one session, judge another."""
import dataclasses

import numpy as np

from softarm_model.analysis.cases.calibrate import calibrate_cases
from softarm_model.analysis.cases.data import marker_names, predict_cases, static_cases
from softarm_model.analysis.cases.discover import discover_cases
from softarm_model.analysis.cases.fitting import case_errors, marker_stats
from softarm_model.model.effects import arm_params


def session_names(recording):
    """Return the sessions the metadata cases name, in order of appearance."""
    return list(dict.fromkeys(str(c['session']) for c in recording.metadata.get('cases') or ()
                              if c.get('session') is not None))


def only_session(recording, session):
    """Return ``recording`` with the metadata cases of ``session`` alone (ValueError: none)."""
    cases = [c for c in recording.metadata.get('cases') or ()
             if str(c.get('session')) == session]
    if not cases:
        raise ValueError(f'no case of session {session!r}; the recording has sessions '
                         f'{session_names(recording)}')
    return dataclasses.replace(recording, metadata={**recording.metadata, 'cases': cases})


def cross_session(recording, params, train, test, effects=None, max_effects=2):
    """
    Calibrate and discover on the cases of session ``train``; judge those of ``test``.

    The shipped route: ``test`` is predicted by the params discover returns on ``train``
    (``heldout_error_m``), the shared parameters (stiffness, tendon effects, base tilt) and
    the mounts fitted on ``train``, which a fit on ``train`` cannot know to have moved.
    Beside it, ``file_mounts_error_m``: the same with the params' own mounts (a user who
    discards the fitted mounts after re-mounting the markers). The tip tracker has no
    mount: its figure is the same in both.
    """
    seen, unseen = only_session(recording, train), only_session(recording, test)
    fitted, calibration = calibrate_cases(seen, params)
    updated, discovery = discover_cases(seen, fitted, effects=effects,
                                        max_effects=max_effects)
    cases = static_cases(unseen, params)
    tensions = np.array([c.tensions for c in cases])
    remounted = updated.replace(markers=arm_params(params).markers)   # the file's mounts
    names, length = marker_names(params), arm_params(params).length
    judged = predict_cases(updated, tensions)
    remounted = predict_cases(remounted, tensions)
    return {
        'train_session': train, 'test_session': test,
        'train_cases': calibration['cases'], 'test_cases': [c.name for c in cases],
        'calibrated': {k: v['value'] for k, v in calibration['parameters'].items()},
        'selected_effects': discovery['selected_effects'],
        'train_heldout_error_m': discovery['after_heldout_error_m'],
        'heldout_error_m': marker_stats(names, cases, judged, length),
        'file_mounts_error_m': marker_stats(names, cases, remounted, length),
        'heldout_per_case_m': {c.name: dict(zip(names, row.tolist()))
                               for c, row in zip(cases, case_errors(cases, judged))},
    }
