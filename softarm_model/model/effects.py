"""
The catalog of effects the model can be extended with (CONTRACT.md), registered once.

Each scalar effect is one ArmParams field, neutral at ``null``. Its physics lives where that field
is read: the mechanics ones (friction, payload, tilt, stiffness) in the solver, the
measurement ones (sensor offset, tension bias) in ``solve`` (``SolveResult.sensor``), the
clock one (time offset) where tracker stamps are aligned with tensions. The simulator, the
solver and discovery all go through this table, so adding an effect is one entry here plus
the field it names.

An effect may carry several parameters (``MultiEffect``: one scalar ``Effect`` per
parameter). ``tracker_registration`` is sensor-side: the tracker frame, not the arm, so
ArmParams does not carry it; its values ride in a ``SensorFrame`` around the ArmParams and
``analysis.recording`` applies them to the predicted sensor pose.
"""
import dataclasses
from dataclasses import dataclass

# Sensor-side fields (the tracker frame against softarm_base), held by SensorFrame.
REGISTRATION_FIELDS = ('registration_angle', 'registration_dx', 'registration_dy')


@dataclass(frozen=True)
class SensorFrame:
    """ArmParams plus the tracker registration: measured = R(angle) p + (dx, dy)."""

    arm: object
    registration_angle: float = 0.0   # [rad] about z
    registration_dx: float = 0.0      # [m]
    registration_dy: float = 0.0      # [m]

    def __getattr__(self, name):
        """Read every other field from the ArmParams."""
        if name == 'arm' or name.startswith('__'):
            raise AttributeError(name)
        return getattr(self.arm, name)

    def replace(self, **changes):
        """Return a copy with fields changed (registration here, the rest in the arm)."""
        own = {k: changes.pop(k) for k in REGISTRATION_FIELDS if k in changes}
        arm = self.arm.replace(**changes) if changes else self.arm
        return dataclasses.replace(self, arm=arm, **own)

    @property
    def registered(self):
        """Return True when the registration is not the identity."""
        return any(getattr(self, k) != 0.0 for k in REGISTRATION_FIELDS)


def arm_params(params):
    """Return the ArmParams of ``params`` (a SensorFrame or ArmParams)."""
    return params.arm if isinstance(params, SensorFrame) else params


def registration(params):
    """Return (angle_rad, dx_m, dy_m) of ``params`` (zeros for plain ArmParams)."""
    return tuple(float(getattr(params, k, 0.0)) for k in REGISTRATION_FIELDS)


@dataclass(frozen=True)
class Effect:
    """One catalog effect: its contract names, its ArmParams field and its search range."""

    name: str            # canonical effect name (CONTRACT.md)
    parameter: str       # canonical parameter name in reports
    field: str           # ArmParams field that carries it
    null: float          # value at which the effect is off
    bounds: tuple        # physically plausible range searched by discovery
    kind: str            # 'mechanics', 'measurement' or 'clock'
    meaning: str

    def apply(self, params, value):
        """Return ``params`` with this effect set to ``value``."""
        if self.field in REGISTRATION_FIELDS and not isinstance(params, SensorFrame):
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

    @property
    def components(self):
        """Return the scalar parameters, in contract order."""
        return self.parts

    @property
    def parameters(self):
        """Return the parameter names."""
        return tuple(p.parameter for p in self.parts)

    @property
    def null(self):
        """Return the values at which the effect is off."""
        return tuple(p.null for p in self.parts)

    def apply(self, params, values):
        """Return ``params`` with the parameters set to ``values`` (in ``parameters`` order)."""
        if len(values) != len(self.parts):
            raise ValueError(f'{self.name} takes {len(self.parts)} values '
                             f'({", ".join(self.parameters)}), got {len(values)}')
        for part, value in zip(self.parts, values):
            params = part.apply(params, value)
        return params

    def value(self, params):
        """Return the current values in ``params``."""
        return tuple(p.value(params) for p in self.parts)


def _registration_part(parameter, field, bound, meaning):
    return Effect('tracker_registration', parameter, field, 0.0, (-bound, bound),
                  'registration', meaning)


EFFECTS = {e.name: e for e in (
    Effect('tendon_friction', 'mu', 'mu', 0.0, (0.0, 0.5), 'mechanics',
           'capstan friction of eq. (1), signed by the direction of tendon motion'),
    Effect('tip_payload', 'mass_kg', 'payload_mass', 0.0, (0.0, 0.3), 'mechanics',
           'point mass at the tip'),
    Effect('sensor_offset', 'offset_m', 'sensor_offset', 0.0, (-0.03, 0.03), 'measurement',
           'tracker sensor sits offset_m beyond the backbone tip along the tip tangent'),
    Effect('base_tilt', 'angle_rad', 'base_tilt', 0.0, (-0.35, 0.35), 'mechanics',
           'gravity direction rotated about z by angle_rad, toward +y'),
    Effect('time_offset', 'offset_s', 'time_offset', 0.0, (-0.5, 0.5), 'clock',
           'tracker pose stamped t shows the arm at tension stamp t - offset_s'),
    Effect('tension_offset', 'bias_n', 'tension_bias', 0.0, (-1.5, 1.5), 'measurement',
           'measured tension minus the tension that actually reaches the arm'),
    Effect('stiffness_scale', 'ei_scale', 'ei_scale', 1.0, (0.5, 2.0), 'mechanics',
           'bending stiffness EI multiplied by ei_scale'),
    MultiEffect('tracker_registration', (
        _registration_part('angle_rad', 'registration_angle', 0.2,
                           'tracker frame rotated about z by angle_rad'),
        _registration_part('dx_m', 'registration_dx', 0.05, 'tracker frame shifted in x'),
        _registration_part('dy_m', 'registration_dy', 0.05, 'tracker frame shifted in y')),
        'registration',
        'the tracker frame is off softarm_base: measured tip = R(angle_rad) p + (dx_m, dy_m), '
        'measured tip angle = phi + angle_rad (p the modelled sensor position)'),
)}


@dataclass(frozen=True)
class TendonEffect:
    """
    A per-tendon catalog effect: one scalar on the tendon ``tendon`` of a 3-D arm.

    ``tendon_gain``: the tension reaching the arm is ``gain`` times the measured one
    (model.arm.Tendon.gain, applied in ``solve``), e.g. a pulley, guide or calibration
    difference between tendons. A common gain of every tendon trades with the stiffness,
    so discovery offers the gains of all tendons but the first (relative gains).
    """

    name: str
    tendon: str
    field: str
    null: float
    bounds: tuple
    kind: str
    meaning: str

    @property
    def parameter(self):
        """Return the parameter name in reports: ``<field>.<tendon>``."""
        return f'{self.field}.{self.tendon}'

    @property
    def components(self):
        """Return the scalar parameters of this effect: itself."""
        return (self,)

    def apply(self, params, value):
        """Return ``params`` with this tendon's field set to ``value``."""
        arm = arm_params(params)
        tendons = tuple(dataclasses.replace(t, **{self.field: float(value)})
                        if t.name == self.tendon else t for t in arm.tendons)
        if tendons == arm.tendons and self.tendon not in arm.tendon_names:
            raise ValueError(f'{self.name}: no tendon {self.tendon!r} in '
                             f'{list(arm.tendon_names)}')
        return params.replace(tendons=tendons)     # a SensorFrame forwards it to its arm

    def value(self, params):
        """Return this effect's current value in ``params``."""
        for t in arm_params(params).tendons:
            if t.name == self.tendon:
                return getattr(t, self.field)
        return self.null


TENDON_EFFECTS = {
    'tendon_gain': {'field': 'gain', 'null': 1.0, 'bounds': (0.6, 1.6), 'kind': 'measurement',
                    'meaning': 'tension reaching the arm = gain x measured tension, per '
                               'tendon (relative to the first tendon)'},
}


def tendon_effects(params, names=None):
    """
    Return the per-tendon effects of a 3-D arm with a tendon list.

    Each of ``TENDON_EFFECTS`` on every tendon but the first; none for a planar arm (its
    pair is not listed).
    """
    tendons = arm_params(params).tendons
    out = []
    for name, spec in TENDON_EFFECTS.items():
        if names is not None and name not in names:
            continue
        out += [TendonEffect(name, t.name, **spec) for t in tendons[1:]]
    return out


@dataclass(frozen=True)
class MarkerEffect:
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

    @property
    def parameter(self):
        """Return the parameter name in reports: ``axial_m.<marker>``."""
        return f'axial_m.{self.marker}'

    @property
    def components(self):
        """Return the scalar parameters of this effect: itself."""
        return (self,)

    def apply(self, params, value):
        """Return ``params`` with this marker's axial offset set to ``value``."""
        arm = arm_params(params)
        if self.marker not in [m.name for m in arm.markers]:
            raise ValueError(f'{self.name}: no marker {self.marker!r}')
        markers = tuple(dataclasses.replace(m, offset=(float(value),) + tuple(m.offset[1:]))
                        if m.name == self.marker else m for m in arm.markers)
        return params.replace(markers=markers)

    def value(self, params):
        """Return this marker's axial offset."""
        for m in arm_params(params).markers:
            if m.name == self.marker:
                return m.offset[0]
        return self.null


def marker_effects(params):
    """
    Return ``marker_mount`` on the markers it applies to.

    Every marker but the last (the tip tracker, whose axial offset is the sensor offset)
    that the file mounts off the axis with no axial component.
    """
    markers = arm_params(params).markers
    return [MarkerEffect('marker_mount', m.name, 0.0, (-0.02, 0.02), 'measurement',
                         'marker mount shifted axial_m along the arm (section x axis)')
            for m in markers[:-1] if m.offset[0] == 0.0]
