"""
The tip Jacobian d(tip pose)/dT and marker derivatives, from the solver's own equations.

The derivative is the tangent-linear twin of the shooting solve (``_sensitivity``): exact
for the discrete RK4 solution that ``solve`` returns, with the shooting unknown M(0)
eliminated by the implicit-function theorem. No finite differences.
"""
from dataclasses import dataclass
import math

import numpy as np

from softarm_model.model import _kernel, _kernel3d, _sensitivity, _sensitivity3d
from softarm_model.model.params import ArmParams
from softarm_model.model.solver import (_compiled, _directions, _NAN3, _NAN9, _result3d,
                                        _shoot3d_single, _tensions, compiled3d, solve,
                                        SolveResult, tension_at_arm)

PLANAR_ROWS = ('x', 'y', 'phi')
# 3-D rows: tip position and the tip frame's small rotation (base frame, rad), omega with
# dR = [omega]x R; the tangent moves by omega x t.
SPATIAL_ROWS = ('x', 'y', 'z', 'rx', 'ry', 'rz')
# The inverse's 3-D rows: tip position and unit tangent (the tip direction).
SPATIAL_POSE_ROWS = ('x', 'y', 'z', 'tx', 'ty', 'tz')
N_TENDONS = _sensitivity.P_M0       # tendons the planar kernel carries (T1, T2)


def tendon_count(params):
    """Return the number of tendons ``params`` describes (the planar model: T1, T2)."""
    if params.spatial:
        return len(params.arm_tendons)
    return N_TENDONS


def _planar_only(params):
    n = tendon_count(params)
    if params.spatial:
        raise ValueError(f'PoseModel is planar ({N_TENDONS} tendons); a {n}-tendon 3-D arm '
                         f'uses SpatialPoseModel')


@dataclass(frozen=True)
class TipJacobian:
    """
    Derivatives of the tip pose and of marker positions with respect to each base tension.

    ``matrix[r, i]`` is d rows[r] / d T_i (m/N, rad/N); ``markers[j, c, i]`` is
    d (x, y)[c] / d T_i of the centroid at arc length ``marker_arc[j]``. Non-OK solves hold
    NaN.
    """

    rows: tuple
    tip: np.ndarray
    matrix: np.ndarray
    marker_arc: np.ndarray
    marker_points: np.ndarray
    markers: np.ndarray
    result: SolveResult

    @property
    def ok(self):
        """Return True where the underlying solve converged."""
        return bool(self.result.ok)

    @classmethod
    def _of(cls, **fields):
        """Build one without the frozen __init__ (trusted fields, all given)."""
        out = object.__new__(cls)
        out.__dict__.update(fields)
        return out


_NO_POINTS = np.empty((0, 2))
_NO_POINTS.setflags(write=False)


def _check_single(params, tensions):
    if not isinstance(params, ArmParams):
        raise ValueError('params must be an ArmParams')
    measured = _tensions(tensions, tendon_count(params))
    if measured.ndim != 1:
        raise ValueError(f'jacobian takes one set of tensions, shape '
                         f'({tendon_count(params)},), got {measured.shape}')
    if measured.size != tendon_count(params):
        raise ValueError(f'tensions must list {tendon_count(params)} tendons, got '
                         f'{measured.size}')
    return measured


def jacobian(params, tensions, *, directions=None, markers=(), initial=None, result=None):
    """
    Solve at ``tensions`` [N] and return the TipJacobian of the tip pose (x, y, phi).

    ``markers`` are undeformed arc lengths [m] whose centroid derivatives are wanted;
    ``initial`` warm-starts the solve; ``result``, a solve already made at these tensions
    and directions, is used instead of solving again. Raises ValueError for bad input.

    3-D params give the rows ``SPATIAL_ROWS`` (tip position and rotation), ``tip`` the
    solve's (x, y, z, qw, qx, qy, qz), and the derivatives of the params' marker_points
    (``markers`` must then be empty).
    """
    measured = _check_single(params, tensions)
    if params.spatial:
        return _jacobian3d(params, measured, directions, markers, initial, result)
    dirs = _directions(directions, measured.shape)
    arc = np.atleast_1d(np.asarray(markers, dtype=float))
    if arc.size and (arc.ndim != 1 or not np.isfinite(arc).all() or (arc < 0).any() or
                     (arc > params.length).any()):
        raise ValueError(f'markers must be arc lengths in [0, {params.length}] m')
    if result is None:
        result = solve(params, measured, directions=dirs, initial=initial)
    elif not isinstance(result, SolveResult) or np.ndim(result.status) != 0:
        raise ValueError('result must be a single SolveResult')
    rows, n = len(PLANAR_ROWS), measured.size
    nan = np.full((rows, n), np.nan)
    if not result.ok:
        return TipJacobian(PLANAR_ROWS, np.full(rows, np.nan), nan, arc,
                           np.full((arc.size, 2), np.nan), np.full((arc.size, 2, n), np.nan),
                           result)
    row, ei_c, ae_c, X = _compiled(params)
    k = row.copy()
    k[_kernel.C_S1], k[_kernel.C_S2] = dirs
    arm, passes = tension_at_arm(measured, 1.0, params.tension_bias)
    nodes = params.nodes
    if not arc.size:        # the tip only: one compiled call
        matrix = np.empty((rows, n))
        _sensitivity.tip_sensitivity(float(result.m0), arm[0], arm[1], k, ei_c, ae_c, nodes,
                                     passes, matrix)
        tip = np.array([result.x[-1], result.y[-1], result.phi[-1]])    # result.tip, faster
        return TipJacobian._of(rows=PLANAR_ROWS, tip=tip, matrix=matrix, marker_arc=arc,
                               marker_points=_NO_POINTS, markers=np.empty((0, 2, n)),
                               result=result)
    curve = np.empty((nodes, _kernel.N_STATE))
    dcurve = np.empty((nodes, _kernel.N_STATE, _sensitivity.N_PARAM))
    dres = np.empty(_sensitivity.N_PARAM)
    _sensitivity.integrate_tangent(float(result.m0), arm[0], arm[1], k, ei_c, ae_c, nodes,
                                   curve, dcurve, dres)
    total = np.empty((nodes, _kernel.N_STATE, n))
    _sensitivity.eliminate(curve, dcurve, dres, nodes, total)
    total *= passes
    tip, matrix = np.empty(rows), np.empty((rows, n))
    _sensitivity.tip_outputs(curve, total, nodes, tip, matrix)
    tip = np.asarray(result.tip, dtype=float)     # identical up to rounding; report solve's
    points = result.points_at(arc)
    dmark = _marker_derivatives(params, result, curve, total, arc)
    return TipJacobian(PLANAR_ROWS, tip, matrix, arc, points, dmark, result)


def _marker_derivatives(params, result, curve, total, arc):
    """Differentiate ``SolveResult.points_at`` (cubic Hermite on nodes) along ``total``."""
    n = total.shape[-1]
    if arc.size == 0:
        return np.empty((0, 2, n))
    X = result.X
    c, s = curve[:, _kernel.S_C], curve[:, _kernel.S_S]
    r = np.hypot(c, s)
    dc, ds = total[:, _kernel.S_C], total[:, _kernel.S_S]
    cross = (c[:, None] * ds - s[:, None] * dc) / r[:, None] ** 3
    cn, sn = c / r, s / r
    dcn, dsn = -sn[:, None] * cross, cn[:, None] * cross
    gx_unit, gy_unit = params.gravity_vector
    w = params.mass / params.length * (params.length - X) + params.payload_mass
    axial = curve[:, _kernel.S_T1] + curve[:, _kernel.S_T2]
    daxial = total[:, _kernel.S_T1] + total[:, _kernel.S_T2]
    ae = params.ae(axial)
    dae = np.polyval(np.polyder(params.ae.coefficients), axial)[:, None] * daxial
    normal = -axial + w * (cn * gx_unit + sn * gy_unit)
    dnormal = -daxial + (w * gx_unit)[:, None] * dcn + (w * gy_unit)[:, None] * dsn
    lam = np.sqrt(1.0 + 2.0 * normal / ae)
    dlam = (dnormal - (normal / ae)[:, None] * dae) / (ae * lam)[:, None]
    i = np.clip(np.searchsorted(X, arc, side='right') - 1, 0, X.size - 2)
    h = X[i + 1] - X[i]
    u = ((arc - X[i]) / h)[:, None]
    h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, (u ** 3 - 2 * u ** 2 + u) * h[:, None]
    h01, h11 = -2 * u ** 3 + 3 * u ** 2, (u ** 3 - u ** 2) * h[:, None]
    out = []
    for state, unit, dunit in ((_kernel.S_X, cn, dcn), (_kernel.S_Y, sn, dsn)):
        dvalue = total[:, state]
        dslope = dlam * unit[:, None] + lam[:, None] * dunit
        out.append(h00 * dvalue[i] + h10 * dslope[i] + h01 * dvalue[i + 1] +
                   h11 * dslope[i + 1])
    return np.stack(out, axis=1)


def spatial_tangent(c, arm, dirs, m0):
    """
    Tangent-linear integration of the 3-D kernel at base moment ``m0`` (the solved one).

    Returns (curve, total d curve/dT_arm (nodes, states, tendons), F_m0) or None if it fails.
    """
    nt = c['cth'].size
    nodes = c['X'].size
    curve = np.empty((nodes, _kernel3d.S_T + nt))
    dcurve = np.empty((nodes, _kernel3d.S_T + nt, nt + 3))
    args = c['args']
    if not _sensitivity3d.integrate_tangent(np.asarray(m0, dtype=float), arm, dirs, *args,
                                            curve, dcurve):
        return None
    total = np.empty((nodes, _kernel3d.S_T + nt, nt))
    f_m0 = np.empty((3, 3))
    if not _sensitivity3d.eliminate(dcurve, total, f_m0):
        return None
    return curve, total, f_m0


def spatial_outputs(curve, total, nodes_wanted, offsets):
    """
    Return points at ``nodes_wanted`` and their derivatives, rotation rates and frames.

    Positions (k, 3) and derivatives (k, 3, n) of the points ``offsets`` (k, 3) in the
    section frames; rotation rates (k, 3, n) and frames (k, 3, 3) at those nodes.
    """
    idx = np.ascontiguousarray(nodes_wanted, dtype=np.int64)
    k, n = idx.size, total.shape[2]
    pos, dpos = np.empty((k, 3)), np.empty((k, 3, n))
    omega, frames = np.empty((k, 3, n)), np.empty((k, 3, 3))
    _sensitivity3d.outputs(curve, total, idx, np.ascontiguousarray(offsets, dtype=float), pos,
                           dpos, omega, frames)
    return pos, dpos, omega, frames


def _arm(c, params, measured):
    """Return the arm's tensions as the solve forms them, and d arm / d measured."""
    return tension_at_arm(measured, c['gains'], c['bias'])


def _jacobian3d(params, measured, directions, markers, initial, result):
    c = compiled3d(params)
    nt = c['cth'].size
    if np.size(markers):
        raise ValueError('a 3-D arm differentiates its marker_points (params); markers must '
                         'be empty')
    dirs = np.ascontiguousarray(_directions(directions, measured.shape), dtype=float)
    tangent = None
    if result is None and (initial is None or (isinstance(initial, SolveResult) and
                                               initial.spatial and
                                               np.ndim(initial.status) == 0)):
        # The solve without its finite-difference warm-start matrix: the tangent below
        # gives the exact one, stored in the result instead.
        curve, info = _shoot3d_single(params, c, measured, dirs, initial, refine=False)
        if info[_kernel3d.I_STATUS] == _kernel3d.OK:
            tangent = spatial_tangent(c, _arm(c, params, measured)[0], dirs,
                                      info[_kernel3d.I_M0:_kernel3d.I_M0 + 3].copy())
            if tangent is not None:
                info[_kernel3d.I_JAC:_kernel3d.I_JAC + 9] = tangent[2].ravel()
        result = _result3d(params, c, curve, info, nt)
    elif result is None:
        result = solve(params, measured, directions=dirs, initial=initial)
    elif (not isinstance(result, SolveResult) or np.ndim(result.status) != 0 or
          not result.spatial):
        raise ValueError('result must be a single 3-D SolveResult')
    rows = len(SPATIAL_ROWS)
    arc = np.array([m.s for m in params.markers], dtype=float)
    k = arc.size

    def nan():
        return TipJacobian(SPATIAL_ROWS, np.full(7, np.nan), np.full((rows, nt), np.nan), arc,
                           np.full((k, 3), np.nan), np.full((k, 3, nt), np.nan), result)

    if not result.ok:
        return nan()
    arm, factor = _arm(c, params, measured)
    out = tangent or spatial_tangent(c, arm, dirs, result.m0)
    if out is None:
        return nan()
    curve, total, _ = out
    total *= factor
    last = c['X'].size - 1
    idx = np.concatenate([[last], c['marker_index']]).astype(int)
    offsets = np.concatenate([np.zeros((1, 3)), c['marker_offset']])
    _, dpos, omega, _ = spatial_outputs(curve, total, idx, offsets)
    matrix = np.concatenate([dpos[0], omega[0]])
    points = result.markers if k else np.empty((0, 3))
    return TipJacobian(SPATIAL_ROWS, np.asarray(result.tip, dtype=float), matrix, arc,
                       points, dpos[1:], result)


class PoseModel:
    """
    The forward map T -> (tip pose, d pose/dT) for the inverse: one compiled call per pose.

    Newton shooting with the exact slope, warm-started from the last M(0) it converged to.
    """

    def __init__(self, params, directions=None):
        """Compile the kernel inputs of ``params`` (``directions``: +1/-1 per tendon)."""
        _planar_only(params)
        self.params = params
        self.tendons = tendon_count(params)
        self.rows = PLANAR_ROWS
        row, self._ei, self._ae, _ = _compiled(params)
        self._k = row.copy()
        dirs = _directions(directions, (self.tendons,))
        self._k[_kernel.C_S1], self._k[_kernel.C_S2] = dirs
        nodes = params.nodes
        self._curve = np.empty((nodes, _kernel.N_STATE))
        self._dcurve = np.empty((nodes, _kernel.N_STATE, _sensitivity.N_PARAM))
        self._total = np.empty((nodes, _kernel.N_STATE, self.tendons))
        self._info = np.empty(_sensitivity.N_JINFO)
        self.m0 = math.nan

    def __call__(self, tensions):
        """Return (ok, tip (rows,), jac (rows, tendons)) at measured ``tensions``."""
        p = self.params
        tip, jac = np.empty(len(self.rows)), np.empty((len(self.rows), self.tendons))
        arm, passes = tension_at_arm(tensions, 1.0, p.tension_bias)
        _sensitivity.shoot_tangent(arm[0], arm[1], self._k, self._ei, self._ae, p.nodes,
                                   p.tolerance, p.max_iterations, self.m0, self._curve,
                                   self._dcurve, self._total, tip, jac, self._info)
        ok = self._info[_sensitivity.J_STATUS] == _kernel.OK
        if ok:
            self.m0 = self._info[_sensitivity.J_M0]
            jac *= passes
        else:
            self.m0 = math.nan
        return ok, tip, jac


class SpatialPoseModel:
    """
    The 3-D forward map T -> (tip position and unit tangent, their derivatives d/dT).

    Rows ``SPATIAL_POSE_ROWS``: the kernel's shooting, warm-started from the last m(0) it
    converged to with the exact d m(L)/d m(0) of the tangent, then one tangent integration.
    """

    def __init__(self, params, directions=None):
        """Compile the kernel inputs of ``params`` (``directions``: +1/-1 per tendon)."""
        if not params.spatial:
            raise ValueError('SpatialPoseModel takes 3-D params; planar ones use PoseModel')
        self.params = params
        self._c = compiled3d(params)
        self.tendons = self._c['cth'].size
        self.rows = SPATIAL_POSE_ROWS
        self._dirs = np.ascontiguousarray(_directions(directions, (self.tendons,)),
                                          dtype=float)
        nodes = self._c['X'].size
        ns = _kernel3d.S_T + self.tendons
        self._curve = np.empty((nodes, ns + _kernel3d.N_EXTRA))
        self._info = np.empty(_kernel3d.N_INFO)
        # Buffers of the tangent pass, reused call to call (allocation was a third of it).
        self._tcurve = np.empty((nodes, ns))
        self._dcurve = np.empty((nodes, ns, self.tendons + 3))
        self._total = np.empty((nodes, ns, self.tendons))
        self._f_m0 = np.empty((3, 3))
        self._out = (np.empty((1, 3)), np.empty((1, 3, self.tendons)),
                     np.empty((1, 3, self.tendons)), np.empty((1, 3, 3)))
        self._last = np.array([nodes - 1], dtype=np.int64)
        self._zero = np.zeros((1, 3))
        self.slope = np.full(9, np.nan)
        self.m0 = math.nan

    def __call__(self, tensions):
        """Return (ok, pose (6,), jac (6, tendons)) at measured ``tensions``."""
        p, c = self.params, self._c
        arm, factor = _arm(c, p, np.asarray(tensions, dtype=float))
        warm = type(self.m0) is np.ndarray
        guess = np.ascontiguousarray(self.m0, dtype=float) if warm else _NAN3
        slope = np.ascontiguousarray(self.slope, dtype=float) if warm else _NAN9
        pose, jac = np.empty(6), np.empty((6, self.tendons))
        self.m0 = math.nan
        if not _sensitivity3d.pose_tangent(arm, self._dirs, *c['args'], p.tolerance,
                                           p.max_iterations, guess, slope, factor,
                                           self._curve, self._info, self._tcurve,
                                           self._dcurve, self._total, self._f_m0, self._last,
                                           self._zero, *self._out, pose, jac):
            return False, np.full(6, np.nan), np.full((6, self.tendons), np.nan)
        self.m0 = self._info[_kernel3d.I_M0:_kernel3d.I_M0 + 3].copy()
        self.slope = self._f_m0.ravel().copy()    # the next call overwrites the buffer
        return True, pose, jac


def pose_model(params, directions=None):
    """Return the inverse's forward map for ``params``: PoseModel or SpatialPoseModel."""
    if params.spatial:
        return SpatialPoseModel(params, directions)
    return PoseModel(params, directions)
