"""
The catalog of effects the model can be extended with (CONTRACT.md): one registry entry each.

An entry names the effect, its parameter(s), its kind and the hook that applies it:

- ``clock``: hook(value, stamps) -> arm stamps (a tracker pose stamped t shows the arm at
  the tension stamp it returns);
- ``tension``: hook(value, measured) -> tensions reaching the arm, with ``record`` its
  inverse for the simulator;
- ``history``: hook(value, tension_stamps, tensions) -> the tension series (m, tendons) the
  arm responds to, for effects that need the past (``viscoelastic_lag``): applied to the
  whole series before it is interpolated at the arm stamps (``arm_history``); the tendon
  directions keep following the measured tensions;
- ``sensor``: hook(value, points, phi) -> what the tracker reports of the modelled sensor
  (planar points (n, 2) and tip angles; 3-D points (..., 3) and tip quaternions or None);
- ``mechanics`` (and entries without a hook): an ArmParams field read where its physics lives
  (``solve``).

Prediction (``analysis.recording.predict``), simulation, calibration and discovery apply the
hooks through ``arm_stamps``, ``arm_history``, ``arm_tensions``, ``recorded_tensions`` and
``sensor_pose`` here, so adding an effect is one ``register`` call with its hook. Values of
fields ArmParams does not have ride in a ``SensorFrame`` around it. Old spellings
(``tension_bias`` for ``tension_offset``, kinds ``measurement`` and ``registration``) are
still read (``lookup``, ``KIND_ALIASES``).
"""
import contextlib
import dataclasses
from dataclasses import dataclass, field as dataclass_field

import numpy as np
from softarm_model.model.lag import first_order_lag
from softarm_model.model.solver import tension_at_arm

# Sensor-side fields (the tracker frame against softarm_base), held by SensorFrame: the
# planar three, then the three a 3-D arm adds (rotation vector x, y and the z shift).
REGISTRATION_FIELDS = ('registration_angle', 'registration_dx', 'registration_dy',
                       'registration_angle_x', 'registration_angle_y', 'registration_dz')


KINDS = ('clock', 'tension', 'mechanics', 'sensor', 'history')
KIND_ALIASES = {'measurement': 'sensor', 'registration': 'sensor'}   # old kind names


def _kind(kind):
    kind = KIND_ALIASES.get(kind, kind)
    if kind not in KINDS:
        raise ValueError(f'effect kind must be one of {KINDS}, got {kind!r}')
    return kind


@dataclass(frozen=True)
class SensorFrame:
    """ArmParams plus what it does not carry: the tracker registration, registered values."""

    arm: object
    registration_angle: float = 0.0   # [rad] about z
    registration_dx: float = 0.0      # [m]
    registration_dy: float = 0.0      # [m]
    registration_angle_x: float = 0.0  # [rad] rotation vector x (3-D arms)
    registration_angle_y: float = 0.0  # [rad] rotation vector y (3-D arms)
    registration_dz: float = 0.0      # [m] (3-D arms)
    values: tuple = ()                # (field, value) of registered effects off ArmParams

    def __getattr__(self, name):
        """Read a registered value, else the field of the ArmParams."""
        if name == 'arm' or name.startswith('__'):
            raise AttributeError(name)
        for key, value in self.values:
            if key == name:
                return value
        return getattr(self.arm, name)

    def replace(self, **changes):
        """Return a copy with fields changed (registration and values here, the rest in arm)."""
        own = {k: changes.pop(k) for k in REGISTRATION_FIELDS if k in changes}
        mine = {k: changes.pop(k) for k in list(changes) if not _arm_field(self.arm, k)}
        values = tuple(sorted({**dict(self.values), **mine}.items())) if mine else self.values
        arm = self.arm.replace(**changes) if changes else self.arm
        return dataclasses.replace(self, arm=arm, values=values, **own)

    @property
    def registered(self):
        """Return True when the registration is not the identity."""
        return any(getattr(self, k) != 0.0 for k in REGISTRATION_FIELDS)


def _arm_field(arm, name):
    return name in {f.name for f in dataclasses.fields(arm)}


def arm_params(params):
    """Return the ArmParams of ``params`` (a SensorFrame or ArmParams)."""
    return params.arm if isinstance(params, SensorFrame) else params


def solve_inputs(params):
    """
    Return what the arm's solve of ``params`` depends on: ``params`` less the registration.

    ``tracker_registration`` acts on the solved sensor only (``sensor_pose``): two params
    equal here give the same solve (``Predictor`` reuses it).
    """
    if not isinstance(params, SensorFrame):
        return params
    return params.arm if not params.values else \
        dataclasses.replace(params, **dict.fromkeys(REGISTRATION_FIELDS, 0.0))


def registration(params):
    """
    Return the ``tracker_registration`` values of ``params`` (zeros for plain ArmParams).

    (angle_rad, dx_m, dy_m) for a planar arm, then angle_x_rad, angle_y_rad, dz_m for a 3-D
    arm (``MultiEffect.parts_of``).
    """
    return tuple(float(v) for v in EFFECTS['tracker_registration'].value(params))


@dataclass(frozen=True)
class Effect:
    """One catalog effect: its contract names, the field that carries it, range, kind, hook."""

    name: str            # canonical effect name (CONTRACT.md)
    parameter: str       # canonical parameter name in reports
    field: str           # the field that carries it (ArmParams, else a SensorFrame value)
    null: float          # value at which the effect is off
    bounds: tuple        # physically plausible range searched by discovery
    kind: str            # 'clock', 'tension', 'mechanics', 'sensor' or 'history' (KINDS)
    meaning: str
    hook: object = dataclass_field(default=None, compare=False)     # see the module doc
    record: object = dataclass_field(default=None, compare=False)   # tension: true -> measured

    def __post_init__(self):
        """Read the old kind names."""
        object.__setattr__(self, 'kind', _kind(self.kind))

    def apply(self, params, value):
        """Return ``params`` with this effect set to ``value``."""
        if not isinstance(params, SensorFrame) and not _arm_field(params, self.field):
            params = SensorFrame(params)
        return params.replace(**{self.field: float(value)})

    def value(self, params):
        """Return this effect's current value in ``params``."""
        return getattr(params, self.field, self.null)

    @property
    def components(self):
        """Return the scalar parameters of this effect: itself."""
        return (self,)


@dataclass(frozen=True)
class MultiEffect:
    """A catalog effect with several parameters, one scalar ``Effect`` each (``parts``)."""

    name: str
    parts: tuple
    kind: str
    meaning: str
    hook: object = dataclass_field(default=None, compare=False)   # hook(values, points, phi)
    spatial: tuple = ()     # the parts a 3-D arm adds after ``parts``

    def __post_init__(self):
        """Read the old kind names."""
        object.__setattr__(self, 'kind', _kind(self.kind))

    @property
    def components(self):
        """Return the scalar parameters of a planar arm, in contract order."""
        return self.parts

    def parts_of(self, params):
        """Return the scalar parameters for ``params``: ``parts``, plus ``spatial`` in 3-D."""
        return self.parts + (self.spatial if arm_params(params).spatial else ())

    @property
    def parameters(self):
        """Return the parameter names."""
        return tuple(p.parameter for p in self.parts)

    @property
    def null(self):
        """Return the values at which the effect is off."""
        return tuple(p.null for p in self.parts)

    def apply(self, params, values):
        """Return ``params`` with the parameters set to ``values`` (``parts_of`` order)."""
        parts = self.parts_of(params)
        values = tuple(np.atleast_1d(np.asarray(values, dtype=float)))
        if len(values) != len(parts):
            arm = '3-D' if len(parts) > len(self.parts) else 'planar'
            raise ValueError(f'{self.name} takes {len(parts)} values for a {arm} arm '
                             f'({", ".join(p.parameter for p in parts)}), got {len(values)}')
        for part, value in zip(parts, values):
            params = part.apply(params, value)
        return params

    def value(self, params):
        """Return the current values in ``params`` (``parts_of`` order)."""
        return tuple(p.value(params) for p in self.parts_of(params))


def parts_of(effect, params):
    """Return the scalar parameters of ``effect`` for ``params`` (a 3-D arm's extra parts)."""
    return effect.parts_of(params) if hasattr(effect, 'parts_of') else effect.components


def label(effect):
    """Return the effect's name in reports, with its tendon or marker: ``tendon_bias.tendon_1``."""
    item = getattr(effect, 'tendon', None) or getattr(effect, 'marker', None)
    return f'{effect.name}.{item}' if item else effect.name


def quantity(part):
    """Return a scalar part's name inside its report entry (a per-tendon effect's quantity)."""
    return getattr(part, 'quantity', None) or part.parameter


def _registration_part(parameter, field, bound, meaning):
    return Effect('tracker_registration', parameter, field, 0.0, (-bound, bound), 'sensor',
                  meaning)


def _shift_clock(offset_s, stamps):
    """``time_offset``: a tracker pose stamped t shows the arm at tension stamp t - offset."""
    return stamps - offset_s


def rotation_matrix(rotvec):
    """Rodrigues: R = cos t I + sin t [k]x + (1 - cos t) k k^T, t = |r|, k = r / t."""
    r = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle == 0.0:
        return np.eye(3)
    k = r / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.cos(angle) * np.eye(3) + np.sin(angle) * cross + \
        (1.0 - np.cos(angle)) * np.outer(k, k)


def rotation_quaternion(rotvec):
    """Return the unit quaternions (..., 4) (w, x, y, z) of rotation vectors (..., 3)."""
    r = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    axis = r / np.where(angle > 0.0, angle, 1.0)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def quaternion_product(a, b):
    """Hamilton product of quaternions (..., 4) stored (w, x, y, z)."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _register(values, points, phi):
    """
    ``tracker_registration``: measured = R(r) p + d, orientation R(r) R(L).

    Planar points (..., 2), values (angle, dx, dy): R(angle) p + (dx, dy), tip angle
    phi + angle. 3-D points (..., 3), values (angle, dx, dy, angle_x, angle_y, dz): the
    rotation vector r = (angle_x, angle_y, angle) and d = (dx, dy, dz); ``phi`` is None or
    the tip quaternions (..., 4) (w, x, y, z), turned to q(r) q.
    """
    values = tuple(values) + (0.0,) * (6 - len(values))
    angle, dx, dy, angle_x, angle_y, dz = values
    if not any(values):
        return points, phi
    if points.shape[-1] == 2:
        if angle_x or angle_y or dz:
            raise ValueError('tracker_registration: a planar arm takes angle_rad, dx_m, dy_m')
        c, s = np.cos(angle), np.sin(angle)
        x, y = points[..., 0], points[..., 1]
        return np.stack([c * x - s * y + dx, s * x + c * y + dy], axis=-1), phi + angle
    rotvec = (angle_x, angle_y, angle)
    out = points @ rotation_matrix(rotvec).T + np.array([dx, dy, dz])
    if phi is not None:
        phi = quaternion_product(rotation_quaternion(rotvec), phi)
    return out, phi


EFFECTS = {e.name: e for e in (
    Effect('tendon_friction', 'mu', 'mu', 0.0, (0.0, 0.5), 'mechanics',
           'capstan friction of eq. (1), signed by the direction of tendon motion'),
    Effect('tip_payload', 'mass_kg', 'payload_mass', 0.0, (0.0, 0.3), 'mechanics',
           'point mass at the tip'),
    Effect('sensor_offset', 'offset_m', 'sensor_offset', 0.0, (-0.03, 0.03), 'sensor',
           'tracker sensor sits offset_m beyond the backbone tip along the tip tangent'),
    MultiEffect('base_tilt', (
        Effect('base_tilt', 'angle_rad', 'base_tilt', 0.0, (-0.35, 0.35), 'mechanics',
               'gravity direction rotated about z by angle_rad, toward +y'),), 'mechanics',
        'gravity direction rotated about z by angle_rad, toward +y; 3-D arms: by the rotation '
        'vector (0, angle_y_rad, angle_rad)',
        spatial=(Effect('base_tilt', 'angle_y_rad', 'base_tilt_y', 0.0, (-0.35, 0.35),
                        'mechanics', 'gravity rotation vector, y component'),)),
    Effect('time_offset', 'offset_s', 'time_offset', 0.0, (-0.5, 0.5), 'clock',
           'tracker pose stamped t shows the arm at tension stamp t - offset_s',
           hook=_shift_clock),
    Effect('viscoelastic_lag', 'tau_s', 'viscoelastic_tau', 0.0, (0.0, 5.0), 'history',
           'the arm responds to a first-order lag, time constant tau_s, of the tension that '
           'reaches it: tau_s dT_arm/dt = T - T_arm per tendon (model.lag)',
           hook=first_order_lag),
    # Subtracted inside solve (the node and the solver's callers pass measured tensions).
    Effect('tension_offset', 'bias_n', 'tension_bias', 0.0, (-1.5, 1.5), 'tension',
           'measured tension minus the tension that actually reaches the arm',
           record=lambda bias_n, true: true + bias_n),
    Effect('stiffness_scale', 'ei_scale', 'ei_scale', 1.0, (0.5, 2.0), 'mechanics',
           'bending stiffness EI multiplied by ei_scale'),
    MultiEffect('tracker_registration', (
        _registration_part('angle_rad', 'registration_angle', 0.2,
                           'tracker frame rotated about z by angle_rad'),
        _registration_part('dx_m', 'registration_dx', 0.05, 'tracker frame shifted in x'),
        _registration_part('dy_m', 'registration_dy', 0.05, 'tracker frame shifted in y')),
        'sensor',
        'the tracker frame is off softarm_base: measured tip = R(angle_rad) p + (dx_m, dy_m), '
        'measured tip angle = phi + angle_rad (p the modelled sensor position); 3-D: R of the '
        'rotation vector (angle_x_rad, angle_y_rad, angle_rad), shift (dx_m, dy_m, dz_m), '
        'tip orientation R R(L)',
        hook=_register, spatial=(
            _registration_part('angle_x_rad', 'registration_angle_x', 0.2,
                               'tracker frame rotation vector, x component'),
            _registration_part('angle_y_rad', 'registration_angle_y', 0.2,
                               'tracker frame rotation vector, y component'),
            _registration_part('dz_m', 'registration_dz', 0.05, 'tracker frame shifted in z'))),
)}
# Old spellings still read: the ArmParams field names of the effects.
ALIASES = {c.field: e.name for e in EFFECTS.values()
           for c in e.components + getattr(e, 'spatial', ()) if c.field != e.name}


def lookup(name):
    """Return the registered effect called ``name`` (or an old spelling of it)."""
    effect = EFFECTS.get(ALIASES.get(name, name))
    if effect is None:
        raise ValueError(f'unknown effect {name!r}; the catalog is {list(EFFECTS)}')
    return effect


def register(effect):
    """Add ``effect`` (an Effect or MultiEffect with its hook) to the catalog."""
    if effect.name in EFFECTS:
        raise ValueError(f'effect {effect.name!r} is registered already')
    if effect.kind != 'mechanics' and effect.hook is None:
        raise ValueError(f'effect {effect.name!r} ({effect.kind}) needs a hook')
    EFFECTS[effect.name] = effect


@contextlib.contextmanager
def registered(effect):
    """Register ``effect`` for the duration of a ``with`` block."""
    register(effect)
    try:
        yield effect
    finally:
        del EFFECTS[effect.name]


def _hooked(kind):
    return [e for e in EFFECTS.values() if e.kind == kind and e.hook is not None]


def _value(effect, params):
    return effect.value(params) if len(effect.components) > 1 else \
        float(effect.value(params))


def arm_stamps(params, stamps):
    """Return the tension stamps the arm is at when the tracker stamps ``stamps`` (clock)."""
    stamps = np.asarray(stamps, dtype=float)
    for effect in _hooked('clock'):
        stamps = effect.hook(_value(effect, params), stamps)
    return stamps


def arm_history(params, stamps, tensions):
    """
    Return the tension series (m, tendons) the arm responds to, from ``tensions`` at ``stamps``.

    The history hooks with a value off their null, in registry order; ``tensions`` itself
    when none is on, so the per-sample path is exactly today's. The series is not clipped:
    a slack tendon's noise around zero averages out in a lag, and the caller clips what it
    interpolates (a tendon cannot push), as without the effect.
    """
    hooked = [e for e in _hooked('history') if _value(e, params) != e.null]
    if not hooked:
        return tensions
    series = np.asarray(tensions, dtype=float)
    for effect in hooked:
        series = effect.hook(_value(effect, params), stamps, series)
    return series


def clock_reach(params, stamps):
    """Return the largest clock shift [s] at the values of ``params`` or any search bound."""
    stamps = np.asarray(stamps, dtype=float)
    reach = [float(np.max(np.abs(arm_stamps(params, stamps) - stamps), initial=0.0))]
    for effect in _hooked('clock'):
        for bound in effect.bounds:
            shifted = effect.hook(bound, stamps)
            reach.append(float(np.max(np.abs(shifted - stamps), initial=0.0)))
    return max(reach)


def hooked_tensions(params, measured):
    """Apply the registered tension hooks (those ``solve`` does not apply itself)."""
    for effect in _hooked('tension'):
        measured = effect.hook(_value(effect, params), measured)
    return measured


def arm_tensions(params, measured):
    """
    Return the tensions that reach the arm from ``measured`` (n, tendons) or (tendons,).

    The hooks, then what ``solve`` applies: tendon gains (3-D), the tension bias, no push.
    """
    arm = arm_params(params)
    measured = hooked_tensions(params, np.maximum(np.asarray(measured, dtype=float), 0.0))
    gains = np.array([t.gain for t in arm.tendons]) if arm.tendons else 1.0
    bias = arm.tension_bias + (np.array([t.bias for t in arm.tendons]) if arm.tendons else 0.0)
    return tension_at_arm(measured, gains, bias)[0]


def recorded_tensions(params, true):
    """Return what the load cells read when ``true`` reaches the arm (the simulator's view)."""
    for effect in reversed([e for e in EFFECTS.values() if e.kind == 'tension']):
        if effect.record is not None:
            true = effect.record(_value(effect, params), true)
    return true


def at_arm(params):
    """Return ``params`` with the tension effects off: the arm fed the tensions it gets."""
    for effect in EFFECTS.values():
        if effect.kind == 'tension' and effect.record is not None:
            params = effect.apply(params, effect.null)
    return params


def sensor_pose(params, points, phi):
    """
    Return what the tracker reports, (points, phi), of the modelled sensor.

    Planar: points (n, 2), phi (n,) the tip angle; 3-D: points (..., 3), phi None or the
    tip quaternions (..., 4) (w, x, y, z).
    """
    points = np.asarray(points, dtype=float)
    for effect in _hooked('sensor'):
        points, phi = effect.hook(_value(effect, params), points, phi)
    return points, phi


class _PerItem:
    """One scalar on one named tendon or marker (``_items`` names them, ``_get``/``_set``)."""

    collection = item_field = ''

    @property
    def parameter(self):
        """Return the parameter name in reports: ``<field>.<tendon>``, ``axial_m.<marker>``."""
        return f'{self._prefix}.{self._item}'

    @property
    def _item(self):
        return getattr(self, self.item_field)

    @property
    def components(self):
        """Return the scalar parameters of this effect: itself."""
        return (self,)

    def apply(self, params, value):
        """Return ``params`` with this effect's item set to ``value``."""
        items = getattr(arm_params(params), self.collection)
        names = [i.name for i in items]
        if self._item not in names:
            raise ValueError(f'{self.name}: no {self.collection[:-1]} {self._item!r} in '
                             f'{names}')
        changed = tuple(self._set(i, float(value)) if i.name == self._item else i
                        for i in items)
        return params.replace(**{self.collection: changed})   # a SensorFrame forwards it

    def value(self, params):
        """Return this effect's current value in ``params``."""
        for i in getattr(arm_params(params), self.collection):
            if i.name == self._item:
                return self._get(i)
        return self.null


@dataclass(frozen=True)
class TendonEffect(_PerItem):
    """
    A per-tendon catalog effect: one scalar on the tendon ``tendon`` of a 3-D arm.

    ``tendon_gain``: the tension reaching the arm is ``gain`` times the measured one
    (model.arm.Tendon.gain, applied in ``solve``), e.g. a pulley, guide or calibration
    difference between tendons. A common gain of every tendon trades with the stiffness,
    so discovery offers the gains of all tendons but the first (relative gains).
    ``tendon_bias``: ``bias`` [N] is lost before the arm on that tendon, max(gain T - bias,
    0) reaches it (Tendon.bias), e.g. friction in a tendon's drive train when the tensions
    are commanded, or a load cell's zero; offered on every tendon (a constant does not
    trade with a stiffness).
    """

    name: str
    tendon: str
    field: str
    null: float
    bounds: tuple
    kind: str
    meaning: str
    quantity: str = ''      # the parameter's name inside its report entry (CONTRACT.md)

    collection, item_field = 'tendons', 'tendon'

    @property
    def _prefix(self):
        return self.field

    def _get(self, tendon):
        return getattr(tendon, self.field)

    def _set(self, tendon, value):
        return dataclasses.replace(tendon, **{self.field: value})


TENDON_EFFECTS = {   # name: (on every tendon, or all but the first; the entry's fields)
    'tendon_gain': (False, {'field': 'gain', 'quantity': 'gain', 'null': 1.0,
                            'bounds': (0.6, 1.6), 'kind': 'tension',
                            'meaning': 'tension reaching the arm = gain x measured tension, '
                                       'per tendon (relative to the first tendon)'}),
    'tendon_bias': (True, {'field': 'bias', 'quantity': 'bias_n', 'null': 0.0,
                           'bounds': (-1.5, 1.5), 'kind': 'tension',
                           'meaning': 'tension lost before the arm on this tendon [N]: '
                                      'max(gain T - bias, 0) reaches it'}),
}


def tendon_effects(params, names=None):
    """
    Return the per-tendon effects of a 3-D arm with a tendon list.

    Each of ``TENDON_EFFECTS`` on its tendons (every one, or all but the first); none for
    a planar arm (its pair is not listed).
    """
    tendons = arm_params(params).tendons
    out = []
    for name, (every, spec) in TENDON_EFFECTS.items():
        if names is not None and name not in names:
            continue
        out += [TendonEffect(name, t.name, **spec) for t in (tendons if every else tendons[1:])]
    return out


def catalog(params, names=None):
    """
    Return the candidate effects for the arm of ``params``, in registry order.

    The registry's entries, then (3-D arms with a tendon list) the per-tendon effects, one
    candidate per tendon (``label``: ``tendon_bias.tendon_1``). ``names`` picks some: a
    catalog name (or an old spelling), a per-tendon effect's name (all its tendons) or one
    label. Unknown names raise ``ValueError`` listing the valid ones.
    """
    per_tendon = tendon_effects(params)
    if names is None:
        return list(EFFECTS.values()) + per_tendon
    valid = list(EFFECTS) + list(dict.fromkeys(e.name for e in per_tendon)) + \
        [label(e) for e in per_tendon]
    out, unknown = [], []
    for name in names:
        name = ALIASES.get(name, name)
        chosen = [EFFECTS[name]] if name in EFFECTS else \
            [e for e in per_tendon if name in (e.name, label(e))]
        out += chosen
        if not chosen:
            unknown.append(name)
    if unknown:
        raise ValueError(f'unknown effects {unknown}; the catalog for this arm is {valid}')
    return list(dict.fromkeys(out))


@dataclass(frozen=True)
class MarkerEffect(_PerItem):
    """
    A per-marker catalog effect: ``marker_mount``.

    The axial component of a marker's rigid offset in its section frame (the mount sits
    ``axial_m`` further along the arm than the file says). Measurement side: the mechanics
    do not change.
    """

    name: str
    marker: str
    null: float
    bounds: tuple
    kind: str
    meaning: str

    collection, item_field, _prefix = 'markers', 'marker', 'axial_m'

    def _get(self, marker):
        return marker.offset[0]

    def _set(self, marker, value):
        return dataclasses.replace(marker, offset=(value,) + tuple(marker.offset[1:]))


def marker_effects(params):
    """
    Return ``marker_mount`` on the markers it applies to.

    Every marker but the last (the tip tracker, whose axial offset is the sensor offset)
    that the file mounts off the axis with no axial component.
    """
    markers = arm_params(params).markers
    return [MarkerEffect('marker_mount', m.name, 0.0, (-0.02, 0.02), 'sensor',
                         'marker mount shifted axial_m along the arm (section x axis)')
            for m in markers[:-1] if m.offset[0] == 0.0]
