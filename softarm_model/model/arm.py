"""
Spatial arm description: tendons, body profiles along s, markers (frozen, validated).

Frames (CONTRACT.md, docs/model3d.md): base at the origin, undeformed axis +x, tendon angles
in the cross-section's y-z plane from +y toward +z. A tendon at angle theta sits at
d(s) (0, cos theta, sin theta) in the cross-section frame and, pulled alone, bends the arm
toward the azimuth theta. Every error names its field as it appears in the params file.
"""
from dataclasses import dataclass, replace
import math

import numpy as np

# Gauss-Legendre nodes on [0, 1] (3 points, exact to degree 5: r(s)^2 of a linear taper).
_GL_X = np.array([0.5 - math.sqrt(0.15), 0.5, 0.5 + math.sqrt(0.15)])
_GL_W = np.array([5.0, 8.0, 5.0]) / 18.0


def _gauss(values):
    """Gauss-Legendre sum over the last axis (``np.dot(_GL_W, v)`` term by term)."""
    return values[..., 0] * _GL_W[0] + values[..., 1] * _GL_W[1] + values[..., 2] * _GL_W[2]


def _finite(field, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or \
            not math.isfinite(value):
        raise ValueError(f'{field} must be a finite number, got {value!r}')
    return float(value)


def _vector(field, value, size=None):
    if isinstance(value, (str, bytes, dict)) or value is None or np.ndim(value) != 1:
        raise ValueError(f'{field} must be a list of numbers, got {value!r}')
    out = tuple(_finite(f'{field}[{i}]', v) for i, v in enumerate(value))
    if size is not None and len(out) != size:
        raise ValueError(f'{field} must have {size} entries, got {len(out)}')
    return out


@dataclass(frozen=True)
class Tendon:
    """
    One tendon: name, angle [rad], offset d(s) = offset + offset_slope s [m], anchor [m].

    ``gain``, ``bias``: the tension reaching the arm is max(gain T - bias, 0) of the measured
    T (effects tendon_gain and tendon_bias).
    """

    name: str
    angle: float
    offset: float
    anchor: float
    offset_slope: float = 0.0
    gain: float = 1.0
    bias: float = 0.0

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or '.' in self.name:
            raise ValueError(f'tendons: a name must be a non-empty string without dots, '
                             f'got {self.name!r}')
        field = f'tendons.{self.name}'
        for key in ('angle', 'offset', 'anchor', 'offset_slope', 'gain', 'bias'):
            object.__setattr__(self, key, _finite(f'{field}.{key}', getattr(self, key)))
        if not 0.0 < self.gain <= 10.0:
            raise ValueError(f'{field}.gain must lie in (0, 10], got {self.gain!r}')
        if self.anchor <= 0:
            raise ValueError(f'{field}.anchor must be > 0, got {self.anchor!r}')
        low = min(self.offset_at(0.0), self.offset_at(self.anchor))
        if low <= 0:
            raise ValueError(f'{field}.offset must stay > 0 up to the anchor, '
                             f'got {low:g} m')

    def offset_at(self, s):
        """Offset d(s) [m] from the axis (a linear profile along s)."""
        return self.offset + self.offset_slope * np.asarray(s, dtype=float)

    @property
    def direction(self):
        """Return the unit vector (y, z) of the tendon in the cross-section plane."""
        return (math.cos(self.angle), math.sin(self.angle))


@dataclass(frozen=True)
class Marker:
    """A tracked point: arc length s [m] and a rigid offset (x, y, z) in the section frame."""

    name: str
    s: float
    offset: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or '.' in self.name:
            raise ValueError(f'marker_points: a name must be a non-empty string without '
                             f'dots, got {self.name!r}')
        field = f'marker_points.{self.name}'
        object.__setattr__(self, 's', _finite(f'{field}.s', self.s))
        if self.s < 0:
            raise ValueError(f'{field}.s must be >= 0, got {self.s!r}')
        object.__setattr__(self, 'offset', _vector(f'{field}.offset', self.offset, 3))


def _law(name, value):
    """Return a body law's coefficients, checked: a factor > 0 from 0 to LAW_CHECK_N."""
    coeffs = _vector(f'body.{name}', value)
    low = min(np.polyval(coeffs, np.linspace(0.0, LAW_CHECK_N, 101))) if coeffs else 0
    if low <= 0:
        raise ValueError(f'body.{name} must give a factor > 0 for tensions 0 to '
                         f'{LAW_CHECK_N:g} N, got {list(coeffs)}')
    return coeffs


def _material(name, value):
    """Return a radius body's youngs_modulus or density, checked (finite, > 0)."""
    value = _finite(f'body.{name}', value)
    if value <= 0.0:
        raise ValueError(f'body.{name} must be > 0, got {value:g}')
    return value


BODY_KINDS = ('radius', 'profiles')
LAW_CHECK_N = 100.0     # a body's stiffness factors must stay positive up to this drive [N]


@dataclass(frozen=True)
class Body:
    """
    Section properties along s, piecewise over ``stations`` (0 ... L).

    ``kind='radius'``: a circular section with a radius linear between stations and the
    material (E, density, Poisson ratio): EI = E pi r^4 / 4, AE = E pi r^2,
    GJ = E / (2 (1 + nu)) pi r^4 / 2, mass per length rho pi r^2.
    ``kind='profiles'``: EI, AE, GJ and mass per length given at the stations, linear between.
    ``ei_law``, ``ae_law``: dimensionless factors of EI(s) and AE(s) in the bending and axial
    drives (the tension dependence of eq. 35-36); 1 by default.
    """

    stations: tuple
    kind: str = 'radius'
    radius: tuple = ()
    youngs_modulus: float = 0.0
    density: float = 0.0
    poisson_ratio: float = 0.5
    ei: tuple = ()
    ae: tuple = ()
    gj: tuple = ()
    mass_per_length: tuple = ()
    ei_law: tuple = (1.0,)      # EI factor f(bending drive), polynomial, highest power first
    ae_law: tuple = (1.0,)      # AE factor g(axial drive), eq. (35)-(36) on a body

    def __post_init__(self):
        for name in ('ei_law', 'ae_law'):
            object.__setattr__(self, name, _law(name, getattr(self, name)))
        st = _vector('body.stations', self.stations)
        object.__setattr__(self, 'stations', st)
        if len(st) < 2 or st[0] != 0.0 or any(b <= a for a, b in zip(st, st[1:])):
            raise ValueError(f'body.stations must rise from 0 with at least two entries, '
                             f'got {list(st)}')
        if self.kind not in BODY_KINDS:
            raise ValueError(f'body: give radius (with youngs_modulus, density) or the '
                             f'profiles ei, ae, gj, mass_per_length, got kind {self.kind!r}')
        names = ('radius',) if self.kind == 'radius' else \
            ('ei', 'ae', 'gj', 'mass_per_length')
        for name in names:
            values = _vector(f'body.{name}', getattr(self, name), len(st))
            object.__setattr__(self, name, values)
            for s, v in zip(st, values):
                if v <= 0:
                    raise ValueError(f'body.{name} must be > 0 everywhere along s, got {v:g} '
                                     f'at s = {s:g} m')
        if self.kind == 'radius':
            for name in ('youngs_modulus', 'density'):
                object.__setattr__(self, name, _material(name, getattr(self, name)))
            nu = _finite('body.poisson_ratio', self.poisson_ratio)
            if not -1.0 < nu <= 0.5:
                raise ValueError(f'body.poisson_ratio must lie in (-1, 0.5], got {nu:g}')
            object.__setattr__(self, 'poisson_ratio', nu)

    def replace(self, **changes):
        """
        Return a validated copy with ``changes`` applied.

        The laws, and a radius body's material (``youngs_modulus``, ``density``), are checked
        alone: no other field's check involves them (the calibration changes them often).
        """
        local = {'ei_law', 'ae_law'} | ({'youngs_modulus', 'density'}
                                        if self.kind == 'radius' else set())
        if not changes or not local.issuperset(changes):
            return replace(self, **changes)
        checked = {name: (_law if name.endswith('_law') else _material)(name, value)
                   for name, value in changes.items()}
        copy = object.__new__(Body)
        copy.__dict__.update(self.__dict__)
        copy.__dict__.update(checked)
        return copy

    def same_shape(self, other):
        """Return True when ``other`` is a body of the same stations, kind and radii."""
        return isinstance(other, Body) and (self.stations, self.kind, self.radius) == \
            (other.stations, other.kind, other.radius)

    @property
    def length(self):
        """Arc length covered [m]."""
        return self.stations[-1]

    def _linear(self, values, s):
        return np.interp(np.asarray(s, dtype=float), self.stations, values)

    def radius_at(self, s):
        """Section radius [m] (NaN for a body given by profiles)."""
        if self.kind != 'radius':
            return np.full(np.shape(s), np.nan)
        return self._linear(self.radius, s)

    def section(self, s):
        """Return EI [N m^2], AE [N], GJ [N m^2] and mass per length [kg/m] at ``s``."""
        if self.kind == 'radius':
            r = self.radius_at(s)
            e, nu = self.youngs_modulus, self.poisson_ratio
            inertia = math.pi * r ** 4 / 4.0
            area = math.pi * r ** 2
            return (e * inertia, e * area, e / (2.0 * (1.0 + nu)) * 2.0 * inertia,
                    self.density * area)
        return tuple(self._linear(getattr(self, name), s)
                     for name in ('ei', 'ae', 'gj', 'mass_per_length'))

    def mass_beyond(self, s):
        """
        Mass [kg] from each arc length ``s`` to the end: ``mass_between(s, L)``, vectorised.

        The same sums in the same order, so the same bits.
        """
        s = np.asarray(s, dtype=float)
        st = np.asarray(self.stations)
        lo, hi = st[:-1], st[1:]
        piece = (hi - lo) * _gauss(self.section(lo[:, None] + (hi - lo)[:, None] * _GL_X)[3])
        k = np.clip(np.searchsorted(st, s, side='right') - 1, 0, piece.size - 1)
        span = np.maximum(hi[k] - s, 0.0)
        total = 0.0 + span * _gauss(self.section(s[..., None] + span[..., None] * _GL_X)[3])
        for j in range(1, piece.size):          # the whole pieces beyond, base to tip
            total = total + np.where(k < j, piece[j], 0.0)
        return total

    def mass_between(self, a, b):
        """Mass [kg] between arc lengths a <= b (exact for both kinds)."""
        cuts = [a] + [s for s in self.stations if a < s < b] + [b]
        total = 0.0
        for lo, hi in zip(cuts, cuts[1:]):
            pts = lo + (hi - lo) * _GL_X
            total += (hi - lo) * float(np.dot(_GL_W, self.section(pts)[3]))
        return total


def tendon_table(tendons):
    """Arrays (angles, offsets at s=0, offset slopes, anchors) of a tendon tuple."""
    return (np.array([t.angle for t in tendons]), np.array([t.offset for t in tendons]),
            np.array([t.offset_slope for t in tendons]),
            np.array([t.anchor for t in tendons]))


def _check_on_arm(group, items, arc, length):
    """Refuse repeated names in ``group`` and an item whose ``arc`` lies beyond the arm."""
    names = [item.name for item in items]
    if len(set(names)) != len(names):
        raise ValueError(f'{group}.names must be distinct, got {names}')
    for item in items:
        s = getattr(item, arc)
        if s > length * (1 + 1e-12):
            raise ValueError(f'{group}.{item.name}.{arc} = {s:g} m lies beyond the arm '
                             f'(length {length:g} m)')


def check_arm(length, tendons, body, markers):
    """Cross-field checks: anchors on the arm, offsets inside the body, unique names."""
    _check_on_arm('tendons', tendons, 'anchor', length)
    if body is not None:
        if abs(body.length - length) > 1e-12 * max(1.0, length):
            raise ValueError(f'body.stations must end at length = {length:g} m, got '
                             f'{body.length:g}')
        if body.kind == 'radius':
            for t in tendons:
                inner = [x for x in body.stations if x < t.anchor]
                s = np.unique(np.concatenate([[0.0, t.anchor], inner]))
                excess = t.offset_at(s) - body.radius_at(s)
                k = int(np.argmax(excess))
                if excess[k] > 0:
                    raise ValueError(f'tendons.{t.name}.offset: {float(t.offset_at(s[k])):g} m '
                                     f'at s = {s[k]:g} m is larger than the body radius '
                                     f'{float(body.radius_at(s[k])):g} m')
    _check_on_arm('marker_points', markers, 's', length)


def check_tendon_names(params, names):
    """Raise ValueError unless ``names`` (e.g. JointState names) are the params' tendons."""
    expected = list(params.tendon_names)
    got = list(names)
    if sorted(got) != sorted(expected) or len(set(got)) != len(got):
        raise ValueError(f"tendons: the input names {got} do not match the params file's "
                         f'tendons {expected}')
    return [got.index(name) for name in expected]
