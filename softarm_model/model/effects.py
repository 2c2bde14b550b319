"""
The catalog of effects the model can be extended with (CONTRACT.md), registered once.

Each effect is one ArmParams field, neutral at ``null``. Its physics lives where that field
is read: the mechanics ones (friction, payload, tilt, stiffness) in the solver, the
measurement ones (sensor offset, tension bias) in ``solve`` (``SolveResult.sensor``), the
clock one (time offset) where tracker stamps are aligned with tensions. The simulator, the
solver and discovery all go through this table, so adding an effect is one entry here plus
the field it names.
"""
from dataclasses import dataclass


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
        return params.replace(**{self.field: float(value)})

    def value(self, params):
        """Return this effect's current value in ``params``."""
        return getattr(params, self.field)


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
)}
