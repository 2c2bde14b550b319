"""The one solve entry point, its result type, and the paper's reference method."""
import dataclasses
from dataclasses import dataclass
import enum
import functools
import math

import numba
import numpy as np

from softarm_model.model import _kernel, _kernel3d
from softarm_model.model.params import ArmParams


class Status(enum.IntEnum):
    """Outcome of a solve, per sample."""

    OK = _kernel.OK
    NOT_CONVERGED = _kernel.NOT_CONVERGED
    NONPHYSICAL = _kernel.NONPHYSICAL    # lambda^2 <= 0 or a stiffness <= 0 on the way
    UNRESOLVED = _kernel.UNRESOLVED      # the root's bend is too tight for the grid: more nodes


METHODS = ('shooting', 'functional')
MODELS = ('planar', 'spatial')


@dataclass(frozen=True)
class SolveResult:
    """
    Centroidal curve and tip for one tension sample, or for a batch (leading axis).

    Curve arrays have shape ``batch + (nodes,)``; ``X`` is the undeformed arc length.
    Samples whose ``status`` is not OK hold NaN, never a shape. ``model`` says which solver
    produced it: 'planar' results carry x, y, phi, T1, T2, M, Q (MODEL.md); 'spatial'
    results carry x, y, z, ``quaternion`` (w, x, y, z) and ``rotation`` of the cross-section
    frame, ``T`` (nodes, tendons), M as the backbone moment in the section frame (3), m0 the
    base section moment (3) and ``jacobian`` (warm-start data); their phi, T1, T2, Q and
    slope are None.
    """

    X: np.ndarray
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    T1: np.ndarray
    T2: np.ndarray
    M: np.ndarray
    N: np.ndarray
    Q: np.ndarray
    lam: np.ndarray
    status: np.ndarray        # Status codes, shape batch
    iterations: np.ndarray
    residual: np.ndarray      # tip free-end moment residual M(L) + (T1 - T2)(L) Rc [N m]
    m0: np.ndarray            # base moment M(0) [N m], eq. (30)
    slope: np.ndarray         # d residual / d M(0) at the solution (warm-start data)
    out_of_range: np.ndarray  # a stiffness law left its calibrated tension range
    sensor: np.ndarray = None  # tracker sensor (x, y[, z]): tip + sensor_offset along tangent
    method: str = 'shooting'
    model: str = 'planar'
    z: np.ndarray = None
    quaternion: np.ndarray = None   # batch + (nodes, 4), (w, x, y, z)
    rotation: np.ndarray = None     # batch + (nodes, 3, 3), columns: section axes x, y, z
    T: np.ndarray = None            # batch + (nodes, tendons), the params' tendon order
    jacobian: np.ndarray = None     # batch + (3, 3), d m(L) / d m(0) (warm-start data)
    markers: np.ndarray = None      # batch + (markers, 3), params' marker_points order
    tendon_names: tuple = ()

    @property
    def ok(self):
        """Return True (per sample) where the solve converged."""
        return self.status == _kernel.OK     # a plain int: comparing with the enum is slow

    @property
    def spatial(self):
        """Return True for a result of the 3-D model."""
        return self.model == 'spatial'

    @property
    def tip(self):
        """Tip pose: planar (x, y, phi), batch + (3,); 3-D (x, y, z, qw, qx, qy, qz)."""
        if self.spatial:
            return np.concatenate([np.stack([self.x[..., -1], self.y[..., -1],
                                             self.z[..., -1]], axis=-1),
                                   self.quaternion[..., -1, :]], axis=-1)
        return np.stack([self.x[..., -1], self.y[..., -1], self.phi[..., -1]], axis=-1)

    @property
    def tendon_tensions(self):
        """Tensions along the arm, ``batch + (nodes, tendons)``, in the params' order."""
        if self.spatial:
            return self.T
        return np.stack([self.T1, self.T2], axis=-1)

    @property
    def warnings(self):
        """Return human-readable warnings as a tuple of str, e.g. laws out of range."""
        n_out = int(np.count_nonzero(self.out_of_range))
        if not n_out:
            return ()
        return (f'stiffness law evaluated outside its calibrated tension range '
                f'({n_out} sample{"s" if n_out > 1 else ""})',)

    @property
    def message(self):
        """One line on the outcome."""
        status = np.atleast_1d(self.status)
        bad = np.count_nonzero(status != _kernel.OK)
        if not bad:
            return 'converged'
        kinds = sorted({Status(int(s)).name.lower() for s in status if s != Status.OK})
        hint = ''
        if np.any(status == Status.UNRESOLVED):
            hint = f' (a bend too tight for {np.shape(self.X)[-1]} nodes: raise nodes)'
        return f'{bad} of {status.size} solves failed: {", ".join(kinds)}{hint}'

    def points_at(self, arc):
        """
        Return centroid positions (batch..., len(arc), 2 or 3) at undeformed arc lengths.

        Cubic Hermite between nodes with the exact tangents r' = lambda (cos phi, sin phi)
        of eq. (14)-(15) (3-D: lambda R e_x), so interpolation adds an O(h^4) error, like
        the integrator. Planar results give (x, y), 3-D ones (x, y, z).
        """
        arc = np.asarray(arc, dtype=float)
        X = self.X
        i = np.clip(np.searchsorted(X, arc, side='right') - 1, 0, X.size - 2)
        h = X[i + 1] - X[i]
        u = (arc - X[i]) / h
        h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, (u ** 3 - 2 * u ** 2 + u) * h
        h01, h11 = -2 * u ** 3 + 3 * u ** 2, (u ** 3 - u ** 2) * h
        out = []
        if self.spatial:
            pairs = [(value, self.lam * self.rotation[..., axis, 0])
                     for axis, value in enumerate((self.x, self.y, self.z))]
        else:
            pairs = ((self.x, self.lam * np.cos(self.phi)),
                     (self.y, self.lam * np.sin(self.phi)))
        for value, slope in pairs:
            out.append(h00 * value[..., i] + h10 * slope[..., i] +
                       h01 * value[..., i + 1] + h11 * slope[..., i + 1])
        return np.stack(out, axis=-1)

    def __len__(self):
        """Batch size (1 for a single solve)."""
        return int(np.size(self.status))

    def warm_start(self, index):
        """Return what a warm start reads (status, m0, slope, jacobian) at batch ``index``."""
        fields = {k: getattr(self, k) for k in ('status', 'm0', 'slope', 'jacobian')}
        return SolveResult._of(model=self.model, **{k: v if v is None else v[index]
                                                    for k, v in fields.items()})

    @classmethod
    def _of(cls, **fields):
        """Build one from trusted solver output: the frozen __init__ costs ~4 us a call."""
        result = object.__new__(cls)
        result.__dict__.update(_RESULT_DEFAULTS, **fields)
        return result


_RESULT_DEFAULTS = {f.name: f.default for f in dataclasses.fields(SolveResult)
                    if f.default is not dataclasses.MISSING}


def _tensions(tensions, count=2):
    arr = np.asarray(tensions, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != count or arr.ndim > 2:
        raise ValueError(f'tensions must have shape ({count},) or (n, {count}) (one per '
                         f"tendon, in the params' order), got {arr.shape}")
    if arr.size == 0:
        raise ValueError('tensions must not be empty')
    lowest = arr.min()
    if not math.isfinite(lowest) or not math.isfinite(arr.max()):
        raise ValueError('tensions must be finite')
    if lowest < 0:
        raise ValueError('tensions must be non-negative (a tendon cannot push)')
    return arr


def _directions(directions, shape):
    if directions is None:
        return np.ones(shape)
    arr = np.asarray(directions, dtype=float)
    if arr.shape != shape:
        arr = np.broadcast_to(arr, shape)
    if not ((arr == 1.0) | (arr == -1.0)).all():
        raise ValueError('directions must be +1 (pulling) or -1 (releasing) per tendon')
    return arr


def _last_first(cached):
    """Wrap a cached function of params: the last params answer by identity (no hash)."""
    last = [(None, None)]      # (params, value): hashing ArmParams costs ~5 us

    @functools.wraps(cached)
    def wrapper(params):
        entry = last[0]
        if entry[0] is not params:
            entry = (params, cached(params))
            last[0] = entry
        return entry[1]
    return wrapper


@_last_first
@functools.lru_cache(maxsize=32)
def _compiled(params):
    """Kernel inputs derived from ``params`` once: constants row, law coefficients, X."""
    gx, gy = params.gravity_vector
    row = np.array([params.length, params.tendon_offset, params.mass / params.length,
                    params.payload_mass, gx, gy, params.mu, params.ei_scale, 1.0, 1.0,
                    params.sensor_offset, *params.ei.calibrated_range,
                    *params.ae.calibrated_range])
    ei_c = np.asarray(params.ei.coefficients, dtype=float)
    ae_c = np.asarray(params.ae.coefficients, dtype=float)
    X = np.linspace(0.0, params.length, params.nodes)
    for array in (row, ei_c, ae_c, X):
        array.setflags(write=False)
    return row, ei_c, ae_c, X


def tension_at_arm(measured, gains, bias):
    """
    Return the tension reaching the arm, and its slope by the measured one.

    Effects tendon_gain, tendon_bias and tension_offset: max(gain T - bias, 0), so the slope
    is the gain or 0 (right-sided at the kink).
    """
    scaled = measured * gains - bias
    return np.maximum(scaled, 0.0), gains * (scaled >= 0.0)


def solve(params, tensions, *, directions=None, initial=None, method='shooting',
          model=None):
    """
    Solve the static shape for measured base tensions [N], one per tendon.

    ``tensions`` has shape (tendons,) or (n, tendons), in ``params.tendon_names`` order
    (planar: T1, T2); ``directions`` (+1 pulling, -1 releasing, per tendon, same shape)
    sets the sign of friction, eq. (1); ``initial`` is a previous result of the same batch
    shape (or a single one) used as a warm start: a sample whose warm start fails is solved
    again cold, so a warm status is never worse than the cold one. ``method`` is
    ``'shooting'`` (fast, compiled) or ``'functional'`` (planar only: the paper's iteration
    on l, Fig. 5, with scipy's adaptive integrator; the reference). ``model`` is
    ``'planar'`` or ``'spatial'``; by default planar params take the planar fast path and
    the others the 3-D rod (docs/model3d.md), which also solves planar params (to the same
    curve).

    Raises ValueError for bad input; a solve that fails returns a non-OK status.
    """
    if not isinstance(params, ArmParams):
        raise ValueError('params must be an ArmParams')
    if method not in METHODS:
        raise ValueError(f'method must be one of {METHODS}, got {method!r}')
    if model is None:
        model = 'spatial' if params.spatial else 'planar'
    if model not in MODELS:
        raise ValueError(f'model must be one of {MODELS}, got {model!r}')
    if model == 'planar' and params.spatial:
        raise ValueError('these params describe a 3-D arm (tendons, body, markers or gz): '
                         'use model="spatial"')
    if model == 'spatial':
        if method != 'shooting':
            raise ValueError('the 3-D model solves by shooting only (reference: '
                             'model.reference3d)')
        return _solve3d(params, tensions, directions, initial)
    measured = _tensions(tensions)
    dirs = _directions(directions, measured.shape)
    single = measured.ndim == 1
    arm = tension_at_arm(np.atleast_2d(measured), 1.0, params.tension_bias)[0]
    dirs = np.atleast_2d(dirs)
    n = arm.shape[0]
    row, ei_c, ae_c, X = _compiled(params)
    curves = np.empty((n, params.nodes, _kernel.N_CURVE))
    info = np.empty((n, _kernel.N_INFO))
    if method == 'functional':
        for i in range(n):
            k = row.copy()
            k[_kernel.C_S1], k[_kernel.C_S2] = dirs[i]
            info[i] = functional_iteration(params, arm[i], dirs[i], curves[i])
            _kernel.finish(curves[i], k, ae_c, params.nodes, info[i])
    else:
        if initial is not None and initial.spatial:
            initial = None
        _shoot(params, row, ei_c, ae_c, arm, dirs, initial, curves, info)
    if single:
        curves, info = curves[0], info[0]
    return _result(X, curves, info, method)


def _shoot(params, row, ei_c, ae_c, arm, dirs, initial, curves, info):
    n = arm.shape[0]
    if n == 1:
        k = row.copy()
        k[_kernel.C_S1], k[_kernel.C_S2] = dirs[0]
        m_guess, slope_guess = math.nan, 0.0
        if initial is not None and np.size(initial.status) == 1 and \
                int(np.ravel(initial.status)[0]) == _kernel.OK:
            m_guess = float(np.ravel(initial.m0)[0])
            slope_guess = float(np.ravel(initial.slope)[0])
        _kernel.shoot(arm[0, 0], arm[0, 1], k, ei_c, ae_c, params.nodes, params.tolerance,
                      params.max_iterations, m_guess, slope_guess, curves[0], info[0])
        if info[0, _kernel.I_STATUS] != _kernel.OK and math.isfinite(m_guess):
            # A warm start that fails is no answer: the cold path (its own start) decides.
            _kernel.shoot(arm[0, 0], arm[0, 1], k, ei_c, ae_c, params.nodes,
                          params.tolerance, params.max_iterations, math.nan, 0.0, curves[0],
                          info[0])
        return
    if initial is None:
        m_guess, slope_guess = np.full(n, np.nan), np.zeros(n)
    else:
        ok = np.broadcast_to(np.asarray(initial.status) == _kernel.OK, (n,))
        m_guess = np.where(ok, np.broadcast_to(initial.m0, (n,)), np.nan)
        slope_guess = np.broadcast_to(np.asarray(initial.slope, dtype=float), (n,)).copy()
    k = np.repeat(row[None, :], n, axis=0)
    k[:, _kernel.C_S1] = dirs[:, 0]
    k[:, _kernel.C_S2] = dirs[:, 1]
    # Neighbours in this order are close, so each sample warm-starts from the previous one.
    order = np.lexsort((arm[:, 0] + arm[:, 1], arm[:, 0] - arm[:, 1], dirs[:, 1], dirs[:, 0]))
    chunks = min(numba.get_num_threads(), max(1, n // 64))
    _kernel.shoot_batch(arm[:, 0], arm[:, 1], k, ei_c, ae_c, params.nodes, params.tolerance,
                        params.max_iterations, m_guess, slope_guess, order, chunks, curves,
                        info)
    retry = np.flatnonzero((info[:, _kernel.I_STATUS] != _kernel.OK) & np.isfinite(m_guess))
    if retry.size:      # warm starts that failed: the cold path (its own start) decides
        sub_curves, sub_info = curves[retry], info[retry]
        _kernel.shoot_batch(arm[retry, 0], arm[retry, 1], k[retry], ei_c, ae_c, params.nodes,
                            params.tolerance, params.max_iterations, np.full(retry.size, np.nan),
                            np.zeros(retry.size), np.arange(retry.size, dtype=order.dtype),
                            retry.size, sub_curves, sub_info)   # one run each: all cold
        curves[retry], info[retry] = sub_curves, sub_info


def _result(X, curves, info, method):
    """Wrap kernel output (batch..., nodes, N_CURVE) and info rows in a SolveResult."""
    return SolveResult._of(X=X, x=curves[..., _kernel.S_X], y=curves[..., _kernel.S_Y],
                           phi=curves[..., _kernel.S_PHI], T1=curves[..., _kernel.S_T1],
                           T2=curves[..., _kernel.S_T2], M=curves[..., _kernel.S_M],
                           N=curves[..., _kernel.K_N], Q=curves[..., _kernel.K_Q],
                           lam=curves[..., _kernel.K_LAM],
                           status=info[..., _kernel.I_STATUS].astype(np.int8),
                           iterations=info[..., _kernel.I_ITER].astype(int),
                           residual=info[..., _kernel.I_RESIDUAL], m0=info[..., _kernel.I_M0],
                           slope=info[..., _kernel.I_SLOPE],
                           out_of_range=info[..., _kernel.I_OUT_OF_RANGE] > 0,
                           sensor=info[..., _kernel.I_SENSOR_X:_kernel.I_SENSOR_Y + 1],
                           method=method)


def functional_iteration(params, arm_tensions, directions, curve, rtol=1e-12, atol=1e-14):
    """
    Run the paper's Fig. 5: iterate l (here the gravity moment about the base) to a fixed point.

    Each pass integrates the ODEs with scipy's DOP853 from M(0) of eq. (30), then recomputes
    the weight's moment about the base from the new shape. Fills ``curve`` (nodes,
    N_CURVE) and returns the kernel's info row.
    """
    from scipy.integrate import solve_ivp     # the reference only: keep scipy out of the fast path
    t1, t2 = (float(v) for v in arm_tensions)
    rc, length = params.tendon_offset, params.length
    rho0, mp = params.mass / length, params.payload_mass
    gx, gy = params.gravity_vector
    s1, s2 = directions
    X = np.linspace(0.0, length, params.nodes)

    def rhs(x_arc, z):
        x, y, phi, ta, tb, m = z[:6]
        w = rho0 * (length - x_arc) + mp
        c, s = math.cos(phi), math.sin(phi)
        n = -(ta + tb) + w * (c * gx + s * gy)
        q = w * (c * gy - s * gx)
        ae = params.ae(ta + tb)
        ei = params.ei_scale * params.ei(abs(ta - tb))
        lam2 = 1.0 + 2.0 * n / ae
        if ae <= 0 or ei <= 0 or lam2 <= 0:
            raise FloatingPointError
        lam = math.sqrt(lam2)
        kappa = -m / (ei * lam)
        dta = -s1 * params.mu * ta * abs(kappa)
        dtb = -s2 * params.mu * tb * abs(kappa)
        # The last two states accumulate the integral of r dX for the weight's moment.
        return [lam * c, lam * s, kappa, dta, dtb, (dtb - dta) * rc + lam * q, x, y]

    def moment_of_weight(sol):
        x_l, y_l, _, _, _, _, ix, iy = sol.y[:, -1]
        # m_p r(L) x g + rho0 * integral(r dX) x g   (2-D cross product)
        return mp * (x_l * gy - y_l * gx) + rho0 * (ix * gy - iy * gx)

    info = np.full(_kernel.N_INFO, np.nan)
    m0 = -(t1 - t2) * rc                 # eq. (30) with l = 0
    info[_kernel.I_STATUS] = Status.NOT_CONVERGED
    for iteration in range(1, 10 * params.max_iterations + 1):
        info[_kernel.I_ITER] = iteration
        try:
            sol = solve_ivp(rhs, (0.0, length), [0, 0, 0, t1, t2, m0, 0, 0], method='DOP853',
                            t_eval=X, rtol=rtol, atol=atol)
        except FloatingPointError:
            info[_kernel.I_STATUS] = Status.NONPHYSICAL
            curve[:] = np.nan           # no pass completed that could be shown
            return info
        m0_next = -(t1 - t2) * rc - moment_of_weight(sol)     # eq. (30): -(T1-T2) Rc + l W
        # Integrating eq. (19) shows the tip residual M(L) + (T1-T2)(L) Rc is m0 - m0_next.
        info[_kernel.I_RESIDUAL], info[_kernel.I_M0] = m0 - m0_next, m0
        if abs(m0 - m0_next) <= 1e-3 * params.tolerance:
            info[_kernel.I_STATUS] = Status.OK
            break
        m0 = m0_next
    x, y, phi, ta, tb, m = sol.y[:6]
    w = rho0 * (length - X) + mp
    c, s = np.cos(phi), np.sin(phi)
    n = -(ta + tb) + w * (c * gx + s * gy)
    curve[:, :_kernel.N_STATE] = np.column_stack([x, y, phi, c, s, ta, tb, m])
    curve[:, _kernel.K_N] = n
    curve[:, _kernel.K_Q] = w * (c * gy - s * gx)
    curve[:, _kernel.K_LAM] = np.sqrt(1.0 + 2.0 * n / params.ae(ta + tb))
    return info


@_last_first
@functools.lru_cache(maxsize=32)
def compiled3d(params):
    """
    Grid and sample data of the 3-D kernel for ``params``, derived once.

    The grid has ``params.nodes`` nodes, more where needed so that every tendon anchor,
    body station and marker lies on a node (the loads jump or kink there). Returns a dict.
    """
    length = params.length
    tendons = params.arm_tendons
    body = params.body
    X, half, act, marker_index = _grid(length, params.nodes,
                                       tuple(t.anchor for t in tendons),
                                       tuple(m.s for m in params.markers),
                                       () if body is None else body.stations)
    if body is None:
        rho0 = params.mass / length
        w = rho0 * (length - half) + params.payload_mass
        fei = np.ones_like(half)
        fae = np.ones_like(half)
        fgj = np.full_like(half, params.gj_ratio)
        ei_c = np.asarray(params.ei.coefficients, dtype=float)
        ae_c = np.asarray(params.ae.coefficients, dtype=float)
        ranges = (*params.ei.calibrated_range, *params.ae.calibrated_range)
    else:
        w = body.mass_beyond(half) + params.payload_mass
        fei, fae, fgj, _ = (np.asarray(v, dtype=float) for v in body.section(half))
        ei_c = np.asarray(body.ei_law, dtype=float)
        ae_c = np.asarray(body.ae_law, dtype=float)
        ranges = (0.0, math.inf, 0.0, math.inf)
    angles = np.array([t.angle for t in tendons])
    d = np.array([t.offset_at(half) for t in tendons]).reshape(len(tendons), half.size)
    kc = np.array([*params.gravity_vector3, params.mu, params.ei_scale, params.sensor_offset,
                   *ranges])
    marker_offset = np.array([m.offset for m in params.markers]).reshape(-1, 3)
    out = {'X': X, 'kc': kc, 'w': w, 'fae': fae, 'fei': fei, 'fgj': fgj, 'd': d, 'act': act,
           'cth': np.cos(angles), 'sth': np.sin(angles), 'ei_c': ei_c, 'ae_c': ae_c,
           'marker_index': marker_index, 'marker_offset': marker_offset}
    out['gains'] = np.array([t.gain for t in tendons])       # effect tendon_gain
    # tension_offset (every tendon) plus tendon_bias (each its own)
    out['bias'] = params.tension_bias + np.array([t.bias for t in tendons])
    for array in out.values():
        array.setflags(write=False)
    out['args'] = _kernel_args(out)
    out['names'] = params.tendon_names
    return out


@functools.lru_cache(maxsize=32)
def _grid(length, nodes, anchors, marker_s, stations):
    """
    Return the 3-D grid X, its half-step points, the tendons' spans and the marker nodes.

    ``nodes`` nodes, more where needed so that every tendon anchor, body station and marker
    lies on a node; a fit changes none of these, so the grid is built once (read-only).
    """
    breaks = sorted({0.0, length, *anchors, *marker_s, *stations})
    cuts = [breaks[0]] + [b for a, b in zip(breaks, breaks[1:]) if b - a > 1e-12 * length]
    cuts[-1] = length
    steps = nodes - 1
    if len(cuts) == 2:
        X = np.linspace(0.0, length, nodes)
    else:
        pieces = [np.linspace(a, b, max(1, round(steps * (b - a) / length)) + 1)[:-1]
                  for a, b in zip(cuts, cuts[1:])]
        X = np.concatenate(pieces + [[length]])
    half = np.empty(2 * X.size - 1)
    half[0::2] = X
    half[1::2] = X[:-1] + 0.5 * np.diff(X)
    act = np.array([[1.0 if anchor >= b - 1e-12 * length else 0.0 for b in X[1:]]
                    for anchor in anchors]).reshape(len(anchors), X.size - 1)
    marker_index = np.array([int(np.argmin(np.abs(X - s))) for s in marker_s], dtype=int)
    for array in (X, half, act, marker_index):
        array.setflags(write=False)
    return X, half, act, marker_index


def _kernel_args(c):
    return (c['X'], c['kc'], c['w'], c['fae'], c['fei'], c['fgj'], c['d'], c['act'], c['cth'],
            c['sth'], c['ei_c'], c['ae_c'])


_NAN3 = np.full(3, np.nan)     # 'no warm start' for the kernel (read, never written)
_NAN9 = np.full(9, np.nan)


def _one_set(values, count):
    """
    Return ``values`` as a contiguous float array of shape (count,), or None.

    The quick check of one solve's input (about 1 us); None sends the input to the full
    validation, which also words the errors.
    """
    if type(values) is not np.ndarray:
        if not isinstance(values, (list, tuple)) or len(values) != count:
            return None
        try:
            values = np.array(values, dtype=float)
        except (TypeError, ValueError):
            return None
    if values.shape != (count,) or values.dtype != np.float64 or \
            not values.flags.c_contiguous:
        return None
    return values


def _single(tensions, directions, count):
    """Return (tensions, directions) of one valid solve input, or None (validate fully)."""
    measured = _one_set(tensions, count)
    if measured is None:
        return None
    listed = measured.tolist()
    if not (min(listed) >= 0.0 and all(map(math.isfinite, listed))):
        return None
    if directions is None:
        return measured, np.ones(count)
    dirs = _one_set(directions, count)
    if dirs is None or not all(v == 1.0 or v == -1.0 for v in dirs.tolist()):
        return None
    return measured, dirs


def _solve3d(params, tensions, directions, initial):
    c = compiled3d(params)
    nt = c['cth'].size
    quick = _single(tensions, directions, nt)
    if quick is not None and (initial is None or (initial.spatial and
                                                  np.ndim(initial.status) == 0)):
        return _solve3d_single(params, c, *quick, initial)
    measured = _tensions(tensions, nt)
    single = measured.ndim == 1
    n = 1 if single else measured.shape[0]
    dirs = np.ones((n, nt)) if directions is None else \
        np.ascontiguousarray(np.atleast_2d(_directions(directions, measured.shape)))
    arm = tension_at_arm(measured.reshape(n, nt), c['gains'], c['bias'])[0]
    args = c['args']
    curves = np.empty((n, c['X'].size, _kernel3d.S_T + nt + _kernel3d.N_EXTRA))
    info = np.empty((n, _kernel3d.N_INFO))
    guess = np.full((n, 3), np.nan)
    jac = np.full((n, 9), np.nan)
    if initial is not None and initial.spatial:
        status = np.ravel(initial.status)
        if status.size == 1:
            if status[0] == _kernel3d.OK:
                guess[:] = initial.m0.reshape(3)
                jac[:] = initial.jacobian.reshape(9)
        elif status.size == n:
            ok = status == _kernel3d.OK
            guess[ok] = initial.m0.reshape(n, 3)[ok]
            jac[ok] = initial.jacobian.reshape(n, 9)[ok]
    _shoot3d_batch(params, args, arm, dirs, guess, jac, curves, info)
    retry = np.flatnonzero((info[:, _kernel3d.I_STATUS] != _kernel3d.OK) &
                           np.isfinite(guess[:, 0]))
    if retry.size:      # warm starts that failed: the cold path (its own start) decides
        sub_curves, sub_info = curves[retry], info[retry]
        _shoot3d_batch(params, args, arm[retry], dirs[retry], np.full((retry.size, 3), np.nan),
                       np.full((retry.size, 9), np.nan), sub_curves, sub_info, cold=True)
        curves[retry], info[retry] = sub_curves, sub_info
    if single:
        curves, info = curves[0], info[0]
    return _result3d(params, c, curves, info, nt)


def _shoot3d_batch(params, args, arm, dirs, guess, jac, curves, info, cold=False):
    """
    Run the kernel on rows of checked input, each warm-started by its guess.

    A row with a NaN guess continues from its converged neighbour, or with ``cold`` starts
    on its own (one run per row).
    """
    n = arm.shape[0]
    if n == 1:
        _kernel3d.shoot(arm[0], dirs[0], *args, params.tolerance, params.max_iterations,
                        guess[0], jac[0], True, curves[0], info[0])
        return
    order = np.arange(n, dtype=np.int64) if cold else _neighbour_order_of(arm, dirs)
    chunks = n if cold else min(numba.get_num_threads(), max(1, n // 64))
    threads = numba.get_num_threads()
    if chunks == 1 < threads:
        # One run: on one thread, without waking the pool (on a busy machine that costs
        # more than a small batch's solves; the same compiled run, the same bits).
        numba.set_num_threads(1)
    try:
        _kernel3d.shoot_batch(arm, dirs, *args, params.tolerance, params.max_iterations,
                              guess, jac, order, chunks, curves, info)
    finally:
        numba.set_num_threads(threads)


def _solve3d_single(params, c, measured, dirs, initial):
    """One 3-D solve of checked input: the batch path less its array handling."""
    curve, info = _shoot3d_single(params, c, measured, dirs, initial)
    return _result3d(params, c, curve, info, measured.size)


def _shoot3d_single(params, c, measured, dirs, initial, refine=True):
    """Run the kernel for one checked input; return its (curve, info)."""
    arm = tension_at_arm(measured, c['gains'], c['bias'])[0]
    curve = np.empty((c['X'].size, _kernel3d.S_T + measured.size + _kernel3d.N_EXTRA))
    info = np.empty(_kernel3d.N_INFO)
    guess, jac = _NAN3, _NAN9
    if initial is not None and initial.status == _kernel3d.OK:
        guess = np.ascontiguousarray(initial.m0, dtype=float).reshape(3)
        jac = np.ascontiguousarray(initial.jacobian, dtype=float).reshape(9)
    _kernel3d.shoot(arm, dirs, *c['args'], params.tolerance, params.max_iterations, guess,
                    jac, refine, curve, info)
    if info[_kernel3d.I_STATUS] != _kernel3d.OK and guess is not _NAN3:
        # A warm start that fails is no answer: the cold path (its continuation) decides.
        _kernel3d.shoot(arm, dirs, *c['args'], params.tolerance, params.max_iterations, _NAN3,
                        _NAN9, refine, curve, info)
    return curve, info


_ORDERS = {}        # input bytes: order (a fit solves the same few batches of inputs often)


def _neighbour_order_of(arm, dirs):
    """Return ``_neighbour_order(arm, dirs)``, remembered for the last 16 inputs."""
    key = (arm.shape, arm.tobytes(), dirs.tobytes())
    order = _ORDERS.pop(key, None)
    if order is None:
        order = _neighbour_order(arm, dirs)
        if len(_ORDERS) >= 16:
            del _ORDERS[next(iter(_ORDERS))]
    _ORDERS[key] = order        # the newest last
    return order


def _neighbour_order(arm, dirs):
    """
    Order samples so that neighbours are close: Z-order (Morton) of the quantised tensions.

    Consecutive samples already close (a time series) keep their order; each sample
    warm-starts from the one before it in its run.
    """
    steps = np.abs(np.diff(arm, axis=0)).max(axis=1) if arm.shape[0] > 1 else np.zeros(0)
    span = np.ptp(arm, axis=0).max()
    if steps.size and span > 0 and np.median(steps) < 0.01 * span:
        return np.arange(arm.shape[0], dtype=np.int64)
    bits = max(1, min(16, 60 // arm.shape[1]))
    lo = arm.min(axis=0)
    scale = (2 ** bits - 1) / np.maximum(np.ptp(arm, axis=0), 1e-300)
    q = ((arm - lo) * scale).astype(np.uint64)
    code = np.zeros(arm.shape[0], dtype=np.uint64)
    for b in range(bits):
        for k in range(arm.shape[1]):
            code |= ((q[:, k] >> np.uint64(b)) & np.uint64(1)) << np.uint64(b * arm.shape[1] + k)
    keys = [code] + [dirs[:, k] for k in range(dirs.shape[1])]
    return np.lexsort(keys).astype(np.int64)


def _result3d(params, c, curves, info, nt):
    ns = _kernel3d.S_T + nt
    rotation = curves[..., _kernel3d.S_R:_kernel3d.S_R + 9]
    rotation = rotation.reshape(rotation.shape[:-1] + (3, 3))
    markers = None
    if params.markers:
        idx = c['marker_index']
        markers = curves[..., idx, :3] + np.einsum('...kab,kb->...ka', rotation[..., idx, :, :],
                                                   c['marker_offset'])
    return SolveResult._of(
        X=c['X'], x=curves[..., 0], y=curves[..., 1], phi=None, T1=None, T2=None,
        M=curves[..., ns + _kernel3d.E_MB:ns + _kernel3d.E_MB + 3],
        N=curves[..., ns + _kernel3d.E_N], Q=None, lam=curves[..., ns + _kernel3d.E_LAM],
        status=info[..., _kernel3d.I_STATUS].astype(np.int8),
        iterations=info[..., _kernel3d.I_ITER].astype(int),
        residual=info[..., _kernel3d.I_RESIDUAL],
        m0=info[..., _kernel3d.I_M0:_kernel3d.I_M0 + 3], slope=None,
        out_of_range=info[..., _kernel3d.I_OUT_OF_RANGE] > 0,
        sensor=info[..., _kernel3d.I_SENSOR:_kernel3d.I_SENSOR + 3], model='spatial',
        z=curves[..., 2], quaternion=curves[..., ns:ns + 4], rotation=rotation,
        T=curves[..., _kernel3d.S_T:ns],
        jacobian=info[..., _kernel3d.I_JAC:_kernel3d.I_JAC + 9].reshape(info.shape[:-1] + (3, 3)),
        markers=markers, tendon_names=c['names'])
