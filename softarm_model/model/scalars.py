"""
The model's scalar parameters by name: what ``online.parameters`` tracks, ``--drift`` moves.

A name is one scalar that the registry (model.effects) or the stiffness description carries:

- a one-parameter catalog effect: its field, the params-file key (``ei_scale``, ``mu``,
  ``payload_mass``, ``base_tilt``, ``sensor_offset``, ``time_offset``, ``tension_bias``, and
  any effect registered later); its effect name (``stiffness_scale``) is read as well;
- a part of a multi-parameter effect: ``<effect>.<parameter>``
  (``tracker_registration.angle_rad``; a 3-D arm adds its three spatial parts);
- a per-tendon effect of a 3-D arm with a tendon list: ``<effect>.<tendon>``
  (``tendon_bias.tendon_1``, ``tendon_gain.tendon_2``), a marker mount
  ``marker_mount.<marker>``;
- a stiffness scalar of a 3-D arm: ``gj_ratio``, and ``body.youngs_modulus`` for a body
  given by radius.

Each has bounds: the catalog's search bounds, or those stated here for the stiffness
scalars. ``scalar_parameters`` lists them for an arm, ``select`` resolves names (an unknown
name is one ValueError line listing the valid ones).
"""
from dataclasses import dataclass, field, replace

from softarm_model.model.effects import ALIASES, arm_params, EFFECTS, marker_effects, \
    tendon_effects

GJ_RATIO_BOUNDS = (0.2, 2.0)        # GJ / EI: nu from -0.5 to 4 spans every plausible section
MODULUS_BOUNDS = (0.5, 2.0)         # body.youngs_modulus: this range of the file's value


@dataclass(frozen=True)
class Scalar:
    """One named scalar parameter: its bounds, kind and the setter that applies it."""

    name: str
    meaning: str
    bounds: tuple
    kind: str            # the effect kind (model.effects.KINDS), or 'stiffness'
    target: object = field(compare=False)   # apply(params, value) and value(params)

    def value(self, params):
        """Return the parameter's value in ``params``."""
        return float(self.target.value(params))

    def apply(self, params, value):
        """Return ``params`` with the parameter set to ``value``."""
        return self.target.apply(params, float(value))


@dataclass(frozen=True)
class _ArmField:
    """A plain ArmParams field (gj_ratio)."""

    field: str

    def value(self, params):
        return getattr(arm_params(params), self.field)

    def apply(self, params, value):
        return params.replace(**{self.field: value})


@dataclass(frozen=True)
class _Modulus:
    """body.youngs_modulus of a body given by radius."""

    def value(self, params):
        return arm_params(params).body.youngs_modulus

    def apply(self, params, value):
        body = replace(arm_params(params).body, youngs_modulus=value)
        return params.replace(body=body)


def scalar_parameters(params):
    """Return {name: Scalar} of every scalar parameter of the arm of ``params``, in order."""
    out = {}
    for effect in EFFECTS.values():
        parts = effect.parts_of(params) if hasattr(effect, 'parts_of') else effect.components
        if len(parts) == 1:
            part = parts[0]
            out[part.field] = Scalar(part.field, effect.meaning, tuple(part.bounds),
                                     effect.kind, part)
            continue
        for part in parts:
            name = f'{effect.name}.{part.parameter}'
            out[name] = Scalar(name, part.meaning, tuple(part.bounds), effect.kind, part)
    for effect in tendon_effects(params) + marker_effects(params):
        item = getattr(effect, 'tendon', None) or getattr(effect, 'marker', None)
        name = f'{effect.name}.{item}'
        out[name] = Scalar(name, effect.meaning, tuple(effect.bounds), effect.kind, effect)
    arm = arm_params(params)
    if arm.spatial:
        out['gj_ratio'] = Scalar('gj_ratio', 'torsional over bending stiffness GJ / EI',
                                 GJ_RATIO_BOUNDS, 'stiffness', _ArmField('gj_ratio'))
    if arm.body is not None and arm.body.kind == 'radius':
        modulus = arm.body.youngs_modulus
        out['body.youngs_modulus'] = Scalar(
            'body.youngs_modulus', "the body's Young's modulus [Pa]",
            tuple(f * modulus for f in MODULUS_BOUNDS), 'stiffness', _Modulus())
    return out


def _canonical(name, known):
    """Return the name ``name`` stands for: itself, or the field of an effect name."""
    if name in known:
        return name
    effect = EFFECTS.get(ALIASES.get(name, name))
    if effect is not None and len(effect.components) == 1 and \
            effect.components[0].field in known:
        return effect.components[0].field
    return None


def select(params, names, exclude_kinds=(), what='parameter'):
    """
    Return the Scalars called ``names`` (a list of names) for the arm of ``params``.

    ``exclude_kinds``: effect kinds not offered. Raises ValueError for an unknown or
    repeated name, in one line listing the valid names.
    """
    known = {k: s for k, s in scalar_parameters(params).items() if s.kind not in exclude_kinds}
    chosen, unknown = [], []
    for name in names:
        canonical = _canonical(name, known)
        if canonical is None:
            unknown.append(name)
        elif known[canonical] in chosen:
            raise ValueError(f'{what} {name} is named twice')
        else:
            chosen.append(known[canonical])
    if unknown:
        plural = 's' if len(unknown) > 1 else ''
        raise ValueError(f'unknown {what}{plural} {", ".join(unknown)}; valid for this arm: '
                         f'{", ".join(known)}')
    if not chosen:
        raise ValueError(f'no {what} named; valid for this arm: {", ".join(known)}')
    return tuple(chosen)
