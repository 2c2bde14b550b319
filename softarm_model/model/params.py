"""Model parameters: one frozen, validated dataclass, and its ROS params YAML form."""
from dataclasses import dataclass, replace
import difflib
import math
import re

import numpy as np
from softarm_model.files import MARKER_LINE, read_yaml, write_atomic
from softarm_model.model.arm import Body, check_arm, Marker, Tendon
from softarm_model.names import NODE_NAME, TENDON_NAMES
import yaml

PLANAR_TENDON_ANGLES = (0.0, math.pi)   # the paper's opposed pair, both in the x-y plane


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

    def nonpositive_at(self):
        """
        Return a tension in the calibrated range where the law is <= 0, or None.

        Worked out once per law (the law is frozen): every ArmParams built around it asks.
        """
        cached = self.__dict__.get('_nonpositive_at')
        if cached is None:
            cached = (self._find_nonpositive(),)
            object.__setattr__(self, '_nonpositive_at', cached)
        return cached[0]

    def _find_nonpositive(self):
        lo, hi = self.calibrated_range
        coeffs = np.trim_zeros(np.asarray(self.coefficients), 'f')
        if coeffs.size == 0:
            return lo
        candidates = [lo]
        if math.isfinite(hi):
            candidates += list(np.linspace(lo, hi, 65))
        elif coeffs.size > 1 and coeffs[0] < 0:
            return math.inf
        roots = np.roots(coeffs) if coeffs.size > 1 else np.array([])
        candidates += [r.real for r in roots
                       if abs(r.imag) <= 1e-9 * max(1.0, abs(r)) and lo <= r.real <= hi]
        for t in candidates:
            if not np.polyval(coeffs, t) > 0:
                return float(t)
        return None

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
    'base_tilt_y': ('gravity rotation vector, y component [rad]: with base_tilt the rotation '
                    'vector (0, base_tilt_y, base_tilt); 3-D model (effect base_tilt)',
                    (-math.pi, math.pi)),
    'ei_scale': ('bending stiffness factor (effect stiffness_scale)', (0.0, 100.0)),
    'sensor_offset': ('tracker sensor beyond the tip along the tangent [m] '
                      '(effect sensor_offset)', (-1.0, 1.0)),
    'time_offset': ('tracker stamp minus the tension stamp it shows [s] '
                    '(effect time_offset)', (-10.0, 10.0)),
    'viscoelastic_tau': ('time constant of the first-order lag of the tensions reaching the '
                         'arm [s] (effect viscoelastic_lag)', (0.0, 100.0)),
    'tension_bias': ('measured minus actual tension [N] (effect tension_offset)',
                     (-100.0, 100.0)),
    'direction_threshold': ('tension reversal [N] that flips a tendon direction (friction '
                            'sign); noise below it never flips', (0.0, 100.0)),
    'gj_ratio': ('torsional over bending stiffness GJ / EI of a law-described arm '
                 '(circular section: 1 / (1 + nu)); 3-D model only', (0.001, 100.0)),
    'gravity': ('gravity vector (gx, gy) or (gx, gy, gz) in softarm_base [m/s^2]', None),
    'ei.coefficients': ('EI(|T1 - T2|) [N m^2] polynomial, highest power first, eq. (35)',
                        None),
    'ei.calibrated_range': ('tension range [N] the EI law was fitted on (lo, hi)', None),
    'ae.coefficients': ('AE(T1 + T2) [N] polynomial, highest power first, eq. (36)', None),
    'ae.calibrated_range': ('tension range [N] the AE law was fitted on (lo, hi)', None),
}
# lower end excluded
OPEN_BELOW = ('length', 'tendon_offset', 'tolerance', 'ei_scale')
INTEGER_PARAMETERS = ('nodes', 'max_iterations')


# Flat ROS parameter names <-> ArmParams. Laws become two parameters each.
_SCALARS = ('length', 'tendon_offset', 'mass', 'nodes', 'tolerance', 'max_iterations', 'mu',
            'payload_mass', 'base_tilt', 'base_tilt_y', 'ei_scale', 'sensor_offset',
            'time_offset', 'viscoelastic_tau', 'tension_bias', 'direction_threshold',
            'gj_ratio')
# Scalars whose check involves no other field (length, tendon_offset and mass do: anchors,
# the per-tendon offsets, the body): ``ArmParams.replace`` validates these alone.
FIELD_LOCAL = frozenset(_SCALARS) - {'length', 'tendon_offset', 'mass'}


def _check(name, value, low=-math.inf, high=math.inf, low_open=False):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    if value < low or value > high or (low_open and value == low):
        bracket = '(' if low_open else '['
        raise ValueError(f'{name} must lie in {bracket}{low}, {high}], got {value!r}')


def _check_scalar(name, value):
    low, high = PARAMETERS[name][1]
    if name in INTEGER_PARAMETERS:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ValueError(f'{name} must be an integer in [{low}, {high}], got {value!r}')
    else:
        _check(name, value, low, high, low_open=name in OPEN_BELOW)


def _tuple_of(name, value, kind):
    if isinstance(value, (str, bytes, dict)) or value is None or np.ndim(value) != 1 or \
            not all(isinstance(v, kind) for v in value):
        raise ValueError(f'{name} must be a list of {kind.__name__}, got {value!r}')
    return tuple(value)


@dataclass(frozen=True)
class ArmParams:
    """
    Everything the solver needs, in SI units. Defaults: the seed paper's I-Support module.

    The six effect fields are the effects of CONTRACT.md (see ``effects.EFFECTS``); each is
    neutral at its default. ``tendons``, ``body`` and ``markers`` describe a spatial arm
    (``model.arm``, docs/model3d.md): without ``tendons`` the arm has the planar pair
    (tendon_1 at angle 0, on +y; tendon_2 at angle pi, on -y; both at ``tendon_offset`` and
    anchored at the tip); with a ``body`` its profiles replace the laws ``ei``, ``ae`` and the
    uniform ``mass``.
    """

    length: float = 0.15            # L [m]
    tendon_offset: float = 0.03     # Rc [m], moment arm of each tendon
    mass: float = 0.14              # arm mass [kg]; rho0 = mass / L (eq. 16)
    gravity: tuple = (9.81, 0.0)    # gravity vector in softarm_base [m/s^2], 2 or 3 entries
    ei: StiffnessLaw = PAPER_EI     # EI(bending drive) [N m^2], eq. (35)
    ae: StiffnessLaw = PAPER_AE     # AE(axial drive) [N], eq. (36)
    nodes: int = 16                 # integration nodes along X (nodes - 1 RK4 steps)
    tolerance: float = 1e-10        # tip moment residual [N m] for convergence
    max_iterations: int = 30
    mu: float = 0.0                 # tendon friction coefficient, eq. (1)
    payload_mass: float = 0.0       # point mass at the tip [kg]
    base_tilt: float = 0.0          # gravity rotated about z toward +y [rad]
    base_tilt_y: float = 0.0        # ... and about y: rotation vector (0, base_tilt_y, base_tilt)
    ei_scale: float = 1.0           # bending stiffness factor
    sensor_offset: float = 0.0      # tracker sensor beyond the tip along the tangent [m]
    time_offset: float = 0.0        # tracker stamp minus the tension stamp it shows [s]
    viscoelastic_tau: float = 0.0   # the arm lags the tensions by this time constant [s]
    tension_bias: float = 0.0       # measured minus actual tension [N]
    direction_threshold: float = 0.3  # tension reversal [N] that flips a tendon's direction
    gj_ratio: float = 2.0 / 3.0     # GJ / EI for a law-described arm (nu = 0.5)
    tendons: tuple = ()             # model.arm.Tendon, in the file's order (3-D)
    body: Body = None               # model.arm.Body: section properties along s (3-D)
    markers: tuple = ()             # model.arm.Marker, in the file's order

    def __post_init__(self):
        for name in _SCALARS:
            _check_scalar(name, getattr(self, name))
        g = self.gravity
        if isinstance(g, (str, bytes, dict)) or g is None or np.ndim(g) != 1 or \
                len(g) not in (2, 3) or not all(isinstance(v, (int, float)) and
                                                not isinstance(v, bool) and math.isfinite(v)
                                                for v in g):
            raise ValueError(f'gravity must be a list of two or three finite numbers '
                             f'(gx, gy[, gz]) [m/s^2], got {g!r}')
        object.__setattr__(self, 'gravity', tuple(float(v) for v in g))
        for name in ('ei', 'ae'):
            law = getattr(self, name)
            if not isinstance(law, StiffnessLaw):
                raise ValueError(f'{name} must be a StiffnessLaw')
            bad = law.nonpositive_at()
            if bad is not None:
                raise ValueError(f'{name}.coefficients: the law is not positive at T = {bad:g} N '
                                 f'inside {name}.calibrated_range {list(law.calibrated_range)}')
        object.__setattr__(self, 'tendons', _tuple_of('tendons', self.tendons, Tendon))
        object.__setattr__(self, 'markers', _tuple_of('marker_points', self.markers, Marker))
        if self.body is not None:
            if not isinstance(self.body, Body):
                raise ValueError('body must be a model.arm.Body')
            for name, default in (('ei', PAPER_EI), ('ae', PAPER_AE), ('mass', 0.14)):
                if getattr(self, name) != default:
                    raise ValueError(f'{name} is given by body (its profiles along s): '
                                     f'set one of the two')
        if self.tendons and self.tendon_offset != 0.03:
            raise ValueError('tendon_offset is given per tendon (tendons.<name>.offset) '
                             'when tendons are listed: set one of the two')
        check_arm(self.length, self.tendons, self.body, self.markers)

    def replace(self, **changes):
        """
        Return a validated copy with ``changes`` applied.

        Changes to scalars no other field's check involves (``FIELD_LOCAL``) validate those
        fields alone: the rest were validated when ``self`` was made, so the copy is as
        valid as a full rebuild would find it, at a fraction of the cost (the estimators
        and fits apply one scalar at a time). So does a new ``body`` alone of the same
        shape (``Body.same_shape``: its stations, kind and radii; a calibration's material
        and laws), which the cross-field checks would find as they found the old one.
        """
        body = changes.get('body')
        if set(changes) == {'body'} and self.body is not None and self.body.same_shape(body):
            pass    # a body of the same shape: the cross-field checks find what they found
        elif changes and FIELD_LOCAL.issuperset(changes):
            for name, value in changes.items():
                _check_scalar(name, value)
        else:
            return replace(self, **changes)
        copy = object.__new__(ArmParams)
        copy.__dict__.update(self.__dict__)
        copy.__dict__.update(changes)
        return copy

    @property
    def spatial(self):
        """Return True when the arm needs the 3-D model (tendon list, body, markers or gz != 0)."""
        return bool(self.tendons or self.body is not None or self.markers or
                    (len(self.gravity) == 3 and self.gravity[2] != 0.0) or self.base_tilt_y)

    @property
    def arm_tendons(self):
        """Return the tendons the solver uses: the list, or the planar pair (angles 0 and pi)."""
        if self.tendons:
            return self.tendons
        return tuple(Tendon(name, angle, self.tendon_offset, self.length)
                     for name, angle in zip(TENDON_NAMES, PLANAR_TENDON_ANGLES))

    @property
    def tendon_names(self):
        """Tendon names in the order ``solve`` takes tensions."""
        return tuple(t.name for t in self.arm_tendons)

    @property
    def total_mass(self):
        """Arm mass [kg] (the body's, when it has one)."""
        if self.body is not None:
            return self.body.mass_between(0.0, self.length)
        return self.mass

    @property
    def gravity_vector(self):
        """Gravity (gx, gy) in softarm_base after the base tilt (rotation about z toward +y)."""
        return self.gravity_vector3[:2]

    @property
    def gravity_vector3(self):
        """
        Gravity (gx, gy, gz) in softarm_base after the base tilt.

        The tilt is the rotation vector (0, base_tilt_y, base_tilt) (Rodrigues); with
        ``base_tilt_y`` = 0 it is the planar rotation about z.
        """
        gx, gy = self.gravity[:2]
        gz = self.gravity[2] if len(self.gravity) == 3 else 0.0
        if self.base_tilt_y:
            a, b = self.base_tilt, self.base_tilt_y
            angle = math.hypot(a, b)
            k = (0.0, b / angle, a / angle)
            g = (gx, gy, gz)
            cross = (k[1] * gz - k[2] * gy, k[2] * gx - k[0] * gz, k[0] * gy - k[1] * gx)
            dot = sum(ki * gi for ki, gi in zip(k, g))
            c, s = math.cos(angle), math.sin(angle)
            return tuple(c * gi + s * ci + (1.0 - c) * dot * ki
                         for gi, ci, ki in zip(g, cross, k))
        c, s = math.cos(self.base_tilt), math.sin(self.base_tilt)
        return (c * gx - s * gy, s * gx + c * gy, gz)


_TENDON_KEYS = ('angle', 'offset', 'offset_slope', 'anchor', 'gain', 'bias')
_TENDON_DEFAULTS = {'gain': 1.0, 'bias': 0.0}    # written only when not at these
_BODY_KEYS = ('stations', 'radius', 'youngs_modulus', 'density', 'poisson_ratio', 'ei', 'ae',
              'gj', 'mass_per_length', 'ei_law', 'ae_law')
_MARKER_KEYS = ('s', 'offset')


def to_ros_parameters(params):
    """Return the flat ``{name: value}`` ROS parameters of ``params``."""
    out = {name: getattr(params, name) for name in _SCALARS}
    out['gravity'] = list(params.gravity)
    for name in ('ei', 'ae'):
        law = getattr(params, name)
        out[f'{name}.coefficients'] = list(law.coefficients)
        out[f'{name}.calibrated_range'] = list(law.calibrated_range)
    if params.tendons:
        out['tendons.names'] = [t.name for t in params.tendons]
        for t in params.tendons:
            for key in _TENDON_KEYS:
                if getattr(t, key) != _TENDON_DEFAULTS.get(key):
                    out[f'tendons.{t.name}.{key}'] = getattr(t, key)
    if params.body is not None:
        body = params.body
        keys = ('stations', 'radius', 'youngs_modulus', 'density', 'poisson_ratio') \
            if body.kind == 'radius' else ('stations', 'ei', 'ae', 'gj', 'mass_per_length')
        for key in keys:
            value = getattr(body, key)
            out[f'body.{key}'] = list(value) if isinstance(value, tuple) else value
        for key in ('ei_law', 'ae_law'):
            if getattr(body, key) != (1.0,):
                out[f'body.{key}'] = list(getattr(body, key))
    if params.markers:
        out['marker_points.names'] = [m.name for m in params.markers]
        for m in params.markers:
            out[f'marker_points.{m.name}.s'] = m.s
            out[f'marker_points.{m.name}.offset'] = list(m.offset)
    return out


MODEL_PARAMETER_NAMES = tuple(to_ros_parameters(ArmParams()))

# Keys only shape_node reads (docs/node.md); the params file may carry them for every tool.
NODE_KEYS = ('frame_id', 'tendon_names', 'tendon_topics', 'path_points', 'markers.enabled',
             'tf.enabled',
             'markers.max_rate', 'markers.line_width', 'diagnostics_period', 'input_timeout',
             'negative_tolerance', 'stamp_reset_count', 'stamp_future_tolerance',
             'stamp_jump', 'jacobian.enabled', 'goals.enabled', 'goals.max_age',
             'goals.use_orientation', 'goals.min_tension', 'goals.max_tension',
             'online.parameters', 'online.tracker_noise', 'online.tension_noise',
             'online.freeze_after_s', 'online.max_age_s', 'online.save_path',
             'qos.input.reliability',
             'qos.input.history', 'qos.input.depth', 'qos.output.reliability',
             'qos.output.history', 'qos.output.depth', 'qos.output.durability',
             'use_sim_time', 'start_type_description_service')
_SPATIAL_KEY = re.compile(r'^(tendons\.names|marker_points\.names|body\.[^.]+|'
                          r'tendons\.[^.]+\.[^.]+|marker_points\.[^.]+\.[^.]+)$')


def is_spatial_key(name):
    """Return True for a 3-D arm key of a params file (tendons.*, marker_points.*, body.*)."""
    return bool(_SPATIAL_KEY.match(name))


# YAML 1.1 (PyYAML, rclpy) reads 1e-10 as a string; YAML 1.2 and rcl read it as a float.
_FLOAT_TEXT = re.compile(r'^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$')


def _number(name, value, integer=False):
    if isinstance(value, str) and not integer and _FLOAT_TEXT.match(value.strip()):
        value = float(value)
    if integer:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f'{name} must be an integer, got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    return float(value)


def _numbers(name, value):
    if isinstance(value, (str, bytes, dict)) or value is None or np.ndim(value) != 1:
        raise ValueError(f'{name} must be a list of numbers, got {value!r}')
    return tuple(_number(f'{name}[{i}]', v) for i, v in enumerate(value))


def _names(name, value):
    if isinstance(value, (str, bytes, dict)) or value is None or np.ndim(value) != 1 or \
            not all(isinstance(v, str) and v for v in value):
        raise ValueError(f'{name} must be a list of names, got {value!r}')
    return tuple(value)


def _spatial_from(values, length):
    """Tendons, body and markers from flat parameters (None where not given)."""
    tendons = body = markers = None
    if 'tendons.names' in values:
        tendons = []
        for n in _names('tendons.names', values['tendons.names']):
            field = f'tendons.{n}'
            for key in ('angle', 'offset'):
                if f'{field}.{key}' not in values:
                    raise ValueError(f'{field}.{key} is missing')
            tendons.append(Tendon(
                n, _number(f'{field}.angle', values[f'{field}.angle']),
                _number(f'{field}.offset', values[f'{field}.offset']),
                _number(f'{field}.anchor', values.get(f'{field}.anchor', length)),
                _number(f'{field}.offset_slope', values.get(f'{field}.offset_slope', 0.0)),
                _number(f'{field}.gain', values.get(f'{field}.gain', 1.0)),
                _number(f'{field}.bias', values.get(f'{field}.bias', 0.0))))
        tendons = tuple(tendons)
    if any(k.startswith('body.') for k in values):
        if 'body.stations' not in values:
            raise ValueError('body.stations is missing')
        kw = {'stations': _numbers('body.stations', values['body.stations'])}
        radius = 'body.radius' in values
        kw['kind'] = 'radius' if radius else 'profiles'
        keys = (('radius', True), ('youngs_modulus', True), ('density', True),
                ('poisson_ratio', False)) if radius else \
            (('ei', True), ('ae', True), ('gj', True), ('mass_per_length', True))
        for key, required in keys:
            name = f'body.{key}'
            if name not in values:
                if required:
                    raise ValueError(f'{name} is missing')
                continue
            profile = key in ('radius', 'ei', 'ae', 'gj', 'mass_per_length')
            kw[key] = _numbers(name, values[name]) if profile else _number(name, values[name])
        for key in ('ei_law', 'ae_law'):
            if f'body.{key}' in values:
                kw[key] = _numbers(f'body.{key}', values[f'body.{key}'])
        body = Body(**kw)
    if 'marker_points.names' in values:
        markers = []
        for n in _names('marker_points.names', values['marker_points.names']):
            field = f'marker_points.{n}'
            if f'{field}.s' not in values:
                raise ValueError(f'{field}.s is missing')
            markers.append(Marker(n, _number(f'{field}.s', values[f'{field}.s']),
                                  _numbers(f'{field}.offset',
                                           values.get(f'{field}.offset', [0.0, 0.0, 0.0]))))
        markers = tuple(markers)
    return tendons, body, markers


def from_ros_parameters(values, base=None):
    """
    Return ``base`` (default: paper values) updated from flat ROS parameters.

    Keys that are not model parameters are ignored (the node keeps its own there; files
    are checked for unknown keys by ``read_ros_parameters``). Raises ValueError naming the
    field for a bad value.
    """
    base = base or ArmParams()
    changes = {}
    for name in _SCALARS:
        if name in values:
            changes[name] = _number(name, values[name], name in INTEGER_PARAMETERS)
    if 'gravity' in values:
        changes['gravity'] = _numbers('gravity', values['gravity'])
    for name in ('ei', 'ae'):
        law = getattr(base, name)
        coeffs = values.get(f'{name}.coefficients', law.coefficients)
        rng = values.get(f'{name}.calibrated_range', law.calibrated_range)
        coeffs = _numbers(f'{name}.coefficients', coeffs)
        rng = _numbers(f'{name}.calibrated_range', rng)
        if len(rng) != 2:
            raise ValueError(f'{name}.calibrated_range must be two numbers [lo, hi], got '
                             f'{list(rng)}')
        try:
            changes[name] = StiffnessLaw(coeffs, rng)
        except ValueError as err:
            raise ValueError(f'{name}: {err}') from None
    length = changes.get('length', base.length)
    tendons, body, markers = _spatial_from(values, length)
    if tendons is not None:
        changes['tendons'] = tendons
    if body is not None:
        changes['body'] = body
    if markers is not None:
        changes['markers'] = markers
    return base.replace(**changes)


# Keys that must hold a mapping in the file (their leaves are listed in the schema).
_MAPPINGS = ('ei', 'ae', 'tendons', 'body', 'marker_points', 'markers', 'qos')


def _flatten(tree, prefix=''):
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def check_keys(flat):
    """
    Refuse keys the schema does not know, with a "did you mean" suggestion.

    The schema: the model parameters, ``NODE_KEYS``, and the 3-D keys ``tendons.names``,
    ``tendons.<name>.{angle,offset,offset_slope,anchor}``, ``body.<key>`` and
    ``marker_points.names``, ``marker_points.<name>.{s,offset}``. Raises ValueError.
    """
    known = set(MODEL_PARAMETER_NAMES) | set(NODE_KEYS)
    groups = {'tendons': _TENDON_KEYS, 'marker_points': _MARKER_KEYS}
    listed = {g: flat.get(f'{g}.names') for g in groups}
    candidates = set(known) | {'tendons.names', 'marker_points.names'} | \
        {f'body.{k}' for k in _BODY_KEYS}
    for group, keys in groups.items():
        names = listed[group] if isinstance(listed[group], list) else []
        candidates |= {f'{group}.{n}.{k}' for n in names if isinstance(n, str) for k in keys}
    for key in flat:
        if key in known:
            continue
        head = key.split('.')[0]
        if key in candidates:
            if head in groups and key != f'{head}.names':
                n = key.split('.')[1]
                if not isinstance(listed[head], list) or n not in listed[head]:
                    raise ValueError(f'{key}: "{n}" is not in {head}.names')
            continue
        if head in _MAPPINGS and key == head:
            raise ValueError(f'{key} must be a mapping (see docs/model3d.md), got '
                             f'{flat[key]!r}')
        if head in known or head in ('gravity',):
            raise ValueError(f'{head} must be a value, not a mapping')
        if _SPATIAL_KEY.match(key) and head in groups:
            n = key.split('.')[1]
            if not isinstance(listed[head], list) or n not in listed[head]:
                raise ValueError(f'{key}: "{n}" is not in {head}.names')
        close = difflib.get_close_matches(key, sorted(candidates), n=1, cutoff=0.6)
        hint = f' (did you mean {close[0]}?)' if close else ''
        raise ValueError(f'unknown parameter {key}{hint}')
    if 'tendons.names' in flat and 'tendon_offset' in flat:
        raise ValueError('tendon_offset is given per tendon (tendons.<name>.offset) when '
                         'tendons are listed: drop tendon_offset')
    if any(k.startswith('body.') for k in flat):
        for key in ('mass', 'ei.coefficients', 'ae.coefficients'):
            if key in flat:
                raise ValueError(f'{key} is given by body (its profiles along s): drop '
                                 f'{key.split(".")[0]} or body')


def read_ros_parameters(path, node_name=NODE_NAME):
    """
    Return the flat ROS parameters for ``node_name`` from a params YAML file.

    The file is checked against the one schema (``check_keys``): unknown keys, mappings
    where values belong and conflicting keys are a ValueError, as are an empty file and
    one without a section for ``node_name``. The file is read by ``files.read_yaml``: a
    regular file, bounded in size and depth, without YAML aliases.
    """
    doc = read_yaml(path, f'params file {path}')
    if doc is None:
        raise ValueError(f'params file {path} is empty')
    if not isinstance(doc, dict):
        raise ValueError(f'params file {path} must map node names to ros__parameters')
    flat = {}
    found = False
    for key in ('/**', f'/**/{node_name}', node_name, f'/{node_name}'):
        section = doc.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            found = True
            flat.update(_flatten(section['ros__parameters']))
    if not found or not flat:
        raise ValueError(f'params file {path} has no "{node_name}: ros__parameters:" section')
    check_keys(flat)
    return flat


def load_params(path):
    """Read ArmParams from a ROS 2 params YAML file (the node's file)."""
    try:
        return from_ros_parameters(read_ros_parameters(path))
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None


def save_params(params, path, extra=None, header=''):
    """
    Write ``params`` (and optional extra node parameters) as a ROS 2 params YAML file.

    ``header``: comment lines put first, then the ``files.MARKER_LINE`` that lets
    ``calibrate --force`` replace it. The file is written all or nothing.
    """
    tree = {}
    values = {**(extra or {}), **to_ros_parameters(params)}
    if params.tendons:
        values.pop('tendon_offset')
    if params.body is not None:
        for key in ('mass', 'ei.coefficients', 'ei.calibrated_range', 'ae.coefficients',
                    'ae.calibrated_range'):
            values.pop(key)
    for name, value in values.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    doc = {f'/**/{NODE_NAME}': {'ros__parameters': tree}}     # any namespace
    write_atomic(path, header + MARKER_LINE +
                 yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
