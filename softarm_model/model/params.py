"""Model parameters: one frozen, validated dataclass, and its ROS params YAML form."""
from dataclasses import dataclass, replace
import math

import numpy as np
import yaml

NODE_NAME = 'softarm_shape'


@dataclass(frozen=True)
class StiffnessLaw:
    """
    A stiffness law k(T) = polyval(coefficients, T), highest power first (eq. 35-36).

    ``calibrated_range`` is the tension interval [N] the law was fitted on; the solver
    flags evaluations outside it.
    """

    coefficients: tuple
    calibrated_range: tuple = (0.0, math.inf)

    def __post_init__(self):
        coeffs = tuple(float(c) for c in np.atleast_1d(self.coefficients))
        lo, hi = (float(v) for v in self.calibrated_range)
        object.__setattr__(self, 'coefficients', coeffs)
        object.__setattr__(self, 'calibrated_range', (lo, hi))
        if not coeffs or not all(math.isfinite(c) for c in coeffs):
            raise ValueError('coefficients must be a non-empty list of finite numbers')
        if math.isnan(lo) or math.isnan(hi) or lo < 0 or hi <= lo:
            raise ValueError(f'calibrated_range must satisfy 0 <= lo < hi, got {(lo, hi)}')

    @classmethod
    def constant(cls, value):
        """Return a tension-independent law."""
        return cls((value,))

    @classmethod
    def linear(cls, slope, intercept, calibrated_range=(0.0, math.inf)):
        """Return k(T) = slope * T + intercept."""
        return cls((slope, intercept), calibrated_range)

    def __call__(self, tension):
        """Evaluate the law at ``tension`` [N]."""
        return np.polyval(self.coefficients, tension)

    def in_range(self, tension):
        """Return True where ``tension`` lies inside the calibrated range."""
        lo, hi = self.calibrated_range
        return (np.asarray(tension) >= lo - 1e-12) & (np.asarray(tension) <= hi + 1e-12)


# Eq. (35) and (36), fitted on single-tendon trials with T up to about 11 N.
PAPER_EI = StiffnessLaw((0.0013, 0.025), (0.0, 11.0))
PAPER_AE = StiffnessLaw((0.0026, -0.17, 3.5, -20.0, 81.0, 42.0), (0.0, 11.0))


# Flat ROS parameter name -> (meaning, valid range or None). The one table of what each
# model parameter means and accepts: ArmParams checks against it, the node declares its
# parameters from it.
PARAMETERS = {
    'length': ('arm length L [m]', (0.0, 10.0)),
    'tendon_offset': ('tendon moment arm Rc [m] (distance of each tendon from the axis)',
                      (0.0, 1.0)),
    'mass': ('arm mass [kg]; rho0 = mass / length, eq. (16)', (0.0, 100.0)),
    'nodes': ('integration nodes along the arm (nodes - 1 RK4 steps)', (3, 100001)),
    'tolerance': ('tip moment residual for convergence [N m]', (0.0, 1.0)),
    'max_iterations': ('shooting iterations at most per solve', (1, 1000)),
    'mu': ('tendon friction coefficient, eq. (1) (effect tendon_friction)', (0.0, 2.0)),
    'payload_mass': ('point mass at the tip [kg] (effect tip_payload)', (0.0, 100.0)),
    'base_tilt': ('gravity rotated about z toward +y [rad] (effect base_tilt)',
                  (-math.pi, math.pi)),
    'ei_scale': ('bending stiffness factor (effect stiffness_scale)', (0.0, 100.0)),
    'sensor_offset': ('tracker sensor beyond the tip along the tangent [m] '
                      '(effect sensor_offset)', (-1.0, 1.0)),
    'time_offset': ('tracker stamp minus the tension stamp it shows [s] '
                    '(effect time_offset)', (-10.0, 10.0)),
    'tension_bias': ('measured minus actual tension [N] (effect tension_offset)',
                     (-100.0, 100.0)),
    'direction_threshold': ('tension reversal [N] that flips a tendon direction (friction '
                            'sign); noise below it never flips', (0.0, 100.0)),
    'gravity': ('gravity vector (gx, gy) in softarm_base [m/s^2]', None),
    'ei.coefficients': ('EI(|T1 - T2|) [N m^2] polynomial, highest power first, eq. (35)',
                        None),
    'ei.calibrated_range': ('tension range [N] the EI law was fitted on (lo, hi)', None),
    'ae.coefficients': ('AE(T1 + T2) [N] polynomial, highest power first, eq. (36)', None),
    'ae.calibrated_range': ('tension range [N] the AE law was fitted on (lo, hi)', None),
}
OPEN_BELOW = ('length', 'tendon_offset', 'tolerance', 'ei_scale')   # lower end excluded
INTEGER_PARAMETERS = ('nodes', 'max_iterations')


# Flat ROS parameter names <-> ArmParams. Laws become two parameters each.
_SCALARS = ('length', 'tendon_offset', 'mass', 'nodes', 'tolerance', 'max_iterations', 'mu',
            'payload_mass', 'base_tilt', 'ei_scale', 'sensor_offset', 'time_offset',
            'tension_bias', 'direction_threshold')


def _check(name, value, low=-math.inf, high=math.inf, low_open=False):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    if value < low or value > high or (low_open and value == low):
        bracket = '(' if low_open else '['
        raise ValueError(f'{name} must lie in {bracket}{low}, {high}], got {value!r}')


@dataclass(frozen=True)
class ArmParams:
    """
    Everything the solver needs, in SI units. Defaults: the seed paper's I-Support module.

    The last six fields are the effects of CONTRACT.md (see ``effects.EFFECTS``); each is
    neutral at its default.
    """

    length: float = 0.15            # L [m]
    tendon_offset: float = 0.03     # Rc [m], moment arm of each tendon
    mass: float = 0.14              # arm mass [kg]; rho0 = mass / L (eq. 16)
    gravity: tuple = (9.81, 0.0)    # gravity vector in softarm_base [m/s^2]
    ei: StiffnessLaw = PAPER_EI     # EI(|T1 - T2|) [N m^2], eq. (35)
    ae: StiffnessLaw = PAPER_AE     # AE(T1 + T2) [N], eq. (36)
    nodes: int = 16                 # integration nodes along X (nodes - 1 RK4 steps)
    tolerance: float = 1e-10        # tip moment residual [N m] for convergence
    max_iterations: int = 30
    mu: float = 0.0                 # tendon friction coefficient, eq. (1)
    payload_mass: float = 0.0       # point mass at the tip [kg]
    base_tilt: float = 0.0          # gravity rotated about z toward +y [rad]
    ei_scale: float = 1.0           # bending stiffness factor
    sensor_offset: float = 0.0      # tracker sensor beyond the tip along the tangent [m]
    time_offset: float = 0.0        # tracker stamp minus the tension stamp it shows [s]
    tension_bias: float = 0.0       # measured minus actual tension [N]
    direction_threshold: float = 0.3  # tension reversal [N] that flips a tendon's direction

    def __post_init__(self):
        for name in _SCALARS:
            value = getattr(self, name)
            low, high = PARAMETERS[name][1]
            if name in INTEGER_PARAMETERS:
                if isinstance(value, bool) or not isinstance(value, int) or \
                        not low <= value <= high:
                    raise ValueError(f'{name} must be an integer in [{low}, {high}], '
                                     f'got {value!r}')
            else:
                _check(name, value, low, high, low_open=name in OPEN_BELOW)
        g = tuple(float(v) for v in np.atleast_1d(self.gravity))
        if len(g) != 2 or not all(math.isfinite(v) for v in g):
            raise ValueError(f'gravity must be two finite numbers (gx, gy), got {self.gravity!r}')
        object.__setattr__(self, 'gravity', g)
        for name in ('ei', 'ae'):
            if not isinstance(getattr(self, name), StiffnessLaw):
                raise ValueError(f'{name} must be a StiffnessLaw')
        if self.ei(0.0) <= 0 and len(self.ei.coefficients) == 1:
            raise ValueError('ei must be positive')
        if self.ae(0.0) <= 0 and len(self.ae.coefficients) == 1:
            raise ValueError('ae must be positive')

    def replace(self, **changes):
        """Return a validated copy with ``changes`` applied."""
        return replace(self, **changes)

    @property
    def gravity_vector(self):
        """Gravity in softarm_base after the base tilt (rotation about z toward +y)."""
        c, s = math.cos(self.base_tilt), math.sin(self.base_tilt)
        gx, gy = self.gravity
        return (c * gx - s * gy, s * gx + c * gy)


def to_ros_parameters(params):
    """Return the flat ``{name: value}`` ROS parameters of ``params``."""
    out = {name: getattr(params, name) for name in _SCALARS}
    out['gravity'] = list(params.gravity)
    for name in ('ei', 'ae'):
        law = getattr(params, name)
        out[f'{name}.coefficients'] = list(law.coefficients)
        out[f'{name}.calibrated_range'] = list(law.calibrated_range)
    return out


MODEL_PARAMETER_NAMES = tuple(to_ros_parameters(ArmParams()))


def from_ros_parameters(values, base=None):
    """
    Return ``base`` (default: paper values) updated from flat ROS parameters.

    Keys that are not model parameters are ignored (the node keeps its own there).
    Raises ValueError naming the field for a bad value.
    """
    base = base or ArmParams()
    changes = {}
    for name in _SCALARS:
        if name in values:
            value = values[name]
            if name in INTEGER_PARAMETERS:
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ValueError(f'{name} must be an integer, got {value!r}')
            elif isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            changes[name] = value
    if 'gravity' in values:
        changes['gravity'] = tuple(values['gravity'])
    for name in ('ei', 'ae'):
        law = getattr(base, name)
        coeffs = values.get(f'{name}.coefficients', law.coefficients)
        rng = values.get(f'{name}.calibrated_range', law.calibrated_range)
        try:
            changes[name] = StiffnessLaw(tuple(coeffs), tuple(rng))
        except (TypeError, ValueError) as err:
            raise ValueError(f'{name}: {err}') from None
    return base.replace(**changes)


def _flatten(tree, prefix=''):
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_ros_parameters(path, node_name=NODE_NAME):
    """Return the flat ROS parameters for ``node_name`` from a params YAML file."""
    try:
        with open(path, encoding='utf-8') as stream:
            doc = yaml.safe_load(stream) or {}
    except OSError as err:
        raise ValueError(f'cannot read params file {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise ValueError(f'params file {path} is not valid YAML: {err}') from None
    if not isinstance(doc, dict):
        raise ValueError(f'params file {path} must map node names to ros__parameters')
    flat = {}
    for key in ('/**', f'/**/{node_name}', node_name, f'/{node_name}'):
        section = doc.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            flat.update(_flatten(section['ros__parameters']))
    if not flat:
        raise ValueError(f'params file {path} has no "{node_name}: ros__parameters:" section')
    return flat


def load_params(path):
    """Read ArmParams from a ROS 2 params YAML file (the node's file)."""
    try:
        return from_ros_parameters(read_ros_parameters(path))
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None


def save_params(params, path, extra=None):
    """Write ``params`` (and optional extra node parameters) as a ROS 2 params YAML file."""
    tree = {}
    for name, value in {**(extra or {}), **to_ros_parameters(params)}.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    doc = {NODE_NAME: {'ros__parameters': tree}}
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(doc, stream, sort_keys=False, default_flow_style=None)
