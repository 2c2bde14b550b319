"""What a static 3-D fit can adjust: the stiffness knobs and the catalog candidates."""
import math

from softarm_model.model import StiffnessLaw
from softarm_model.model.effects import arm_params, EFFECTS, marker_effects, parts_of, \
    tendon_effects

SLOPE_BOUND = 0.2           # |d factor / d tension| of a body law [1/N]
# Catalog effects that act on a static 3-D arm (time and friction do not).
STATIC_EFFECTS = ('base_tilt',)
# ... and those offered on static cases only when named (``effects``): on the measured
# SoRoMoX cases a 6-parameter frame turn would stand in for what the model lacks.
STATIC_ON_REQUEST = ('tracker_registration',)
# ... and on the holds of a time series (loading and unloading holds carry friction).
HOLD_EFFECTS = ('base_tilt', 'sensor_offset', 'tip_payload', 'tendon_friction',
                'tension_offset', 'tracker_registration')


# Calibration knobs: (name, meaning, start, bounds, apply(params, value)).
def _scale_body(params, factor):
    arm = arm_params(params)
    body = arm.body
    if body is None or body.kind != 'radius':
        raise ValueError('calibrating a static 3-D arm needs a body given by radius and '
                         'youngs_modulus (body.radius)')
    return params.replace(body=body.replace(youngs_modulus=body.youngs_modulus * factor))


def _law(params, name, slope):
    body = arm_params(params).body
    law = tuple(getattr(body, name))
    base = law[-1] if law else 1.0
    return params.replace(body=body.replace(**{name: (float(slope), base)}))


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


def _effect_knob(effect, session=None):
    """Return a knob tuple; a per-session knob carries its session fifth."""
    lo, hi = effect.bounds
    knob = (effect.meaning, effect.null, (lo, hi), effect.apply)
    return knob if session is None else knob + (session,)


def knob_session(knob):
    """Return the session a knob applies to, None for a shared knob (every case)."""
    return knob[4] if len(knob) > 4 else None


def _per_session(table, sessions):
    """
    Return ``table`` with each knob once per session: ``<name>.<session>``, tagged.

    One session (or none named): the table as it is, its knobs shared.
    """
    sessions = [s for s in sessions or () if s is not None]
    if len(sessions) < 2:
        return table
    return {f'{name}.{s}': knob + (s,) for name, knob in table.items() for s in sessions}


# A multi-parameter effect (tracker_registration) is one scalar knob per parameter, named
# ``<effect>.<parameter>``: its knobs are screened, claimed and reported together.
def effect_knobs(effect, params):
    """Return the knobs of one catalog effect: {knob name: knob}."""
    parts = parts_of(effect, params)
    if len(parts) == 1:
        return {parts[0].parameter: _effect_knob(parts[0])}
    return {f'{effect.name}.{p.parameter}': _effect_knob(p) for p in parts}


def knob_groups(table):
    """
    Return {candidate: knob names}: one knob each, a multi-parameter effect's together.

    A per-session multi-parameter effect is one candidate per session,
    ``<effect>.<session>``.
    """
    groups = {}
    for name, knob in table.items():
        head = name.split('.')[0]
        multi = head in EFFECTS and len(EFFECTS[head].components) > 1
        session = knob_session(knob)
        key = name if not multi else head if session is None else f'{head}.{session}'
        groups.setdefault(key, []).append(name)
    return {k: tuple(v) for k, v in groups.items()}


def effect_of(candidate):
    """Return the catalog effect name of a candidate (``tracker_registration.session_b``)."""
    return candidate.split('.')[0]


def candidate_knobs(params, effects=None, holds=False, sessions=None):
    """
    Effects a static 3-D recording can test: per-tendon ones and the static catalog.

    ``holds``: the cases are holds of a time series (``HOLD_EFFECTS``); static cases add
    ``STATIC_ON_REQUEST`` when ``effects`` names them. ``sessions``: the cases' recording
    sessions; with two or more, every measurement-side effect (kind ``sensor``: the marker
    mounts, the tracker registration) is one knob per session, ``<knob>.<session>``, that
    moves that session's cases only; the mechanics' effects stay shared.
    """
    out = {e.parameter: _effect_knob(e) for e in tendon_effects(params, effects)}
    if effects is None or 'marker_mount' in effects:
        out.update(_per_session({e.parameter: _effect_knob(e) for e in marker_effects(params)},
                                sessions))
    offered = HOLD_EFFECTS if holds else \
        STATIC_EFFECTS + (STATIC_ON_REQUEST if effects is not None else ())
    for name in offered:
        if effects is None or name in effects:
            knobs = effect_knobs(EFFECTS[name], params)
            out.update(_per_session(knobs, sessions) if EFFECTS[name].kind == 'sensor'
                       else knobs)
    return out
