"""
Static multi-marker recordings of a 3-D arm: calibrate and discover on the cases.

A recording whose metadata lists static ``cases`` (name, tensions, start_s/end_s from the
bag start; docs/replay.md) and whose params define markers is fitted on every marker, not
the tip alone. Each case is one static shape: its mean marker positions are the data, the
errors are 3-D Euclidean per sample (as the SoRoMoX authors report them). Every held-out
figure comes from leave-one-case-out: case k is predicted by parameters fitted on the
other cases only. A case may name its recording ``session`` (metadata): the
measurement-side effects (marker mounts, the tracker registration) are then fitted per
session and move only that session's cases, the mechanics once (``candidate_knobs``,
``Fitter``); ``sessions.cross_session`` fits on one session and judges another.

A time-series recording of a 3-D arm (no ``cases`` in its metadata) is fitted the same way
on its static holds (``analysis.holds.find_holds``): each hold becomes a case, with the
hold's mean tensions and its tendon directions (friction, eq. 1); the data are the tip
tracker and the params' markers, or the tip alone when the params define none.
"""
from softarm_model.analysis.cases.calibrate import calibrate_cases
from softarm_model.analysis.cases.data import Case, case_index, case_sessions, from_holds, \
    hold_cases, marker_names, predict_cases, sessions_of, static_cases, TIP
from softarm_model.analysis.cases.discover import CLAIM_M, discover_cases
from softarm_model.analysis.cases.fitting import case_errors, Fitter, marker_stats, \
    sample_errors
from softarm_model.analysis.cases.knobs import CALIBRATE_KNOBS, candidate_knobs, \
    default_knobs, effect_knobs, HOLD_EFFECTS, knob_groups, knob_session, KNOBS, LAW_KNOBS, \
    STATIC_EFFECTS
from softarm_model.analysis.cases.sessions import cross_session, only_session, session_names

__all__ = ['CALIBRATE_KNOBS', 'calibrate_cases', 'candidate_knobs', 'Case', 'case_errors',
           'case_index', 'case_sessions', 'CLAIM_M', 'cross_session', 'default_knobs',
           'discover_cases', 'effect_knobs', 'Fitter', 'from_holds', 'HOLD_EFFECTS',
           'hold_cases', 'KNOBS', 'knob_groups', 'knob_session', 'LAW_KNOBS', 'marker_names',
           'marker_stats', 'only_session', 'predict_cases', 'sample_errors', 'session_names',
           'sessions_of', 'STATIC_EFFECTS', 'static_cases', 'TIP']
