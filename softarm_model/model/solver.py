"""The one solve entry point, its result type, and the paper's reference method."""
from dataclasses import dataclass, replace
import enum
import math

import numpy as np
from scipy.integrate import solve_ivp

from softarm_model.model import _kernel
from softarm_model.model.params import ArmParams


class Status(enum.IntEnum):
    """Outcome of a solve, per sample."""

    OK = _kernel.OK
    NOT_CONVERGED = _kernel.NOT_CONVERGED
    NONPHYSICAL = _kernel.NONPHYSICAL    # lambda^2 <= 0 or a stiffness <= 0 on the way


METHODS = ('shooting', 'functional')


@dataclass(frozen=True)
class SolveResult:
    """
    Centroidal curve and tip for one tension pair, or for a batch (leading axis).

    Curve arrays have shape ``batch + (nodes,)``; ``X`` is the undeformed arc length.
    Samples whose ``status`` is not OK hold NaN, never a shape.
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
    sensor: np.ndarray = None  # tracker sensor (x, y): tip + sensor_offset along the tangent
    method: str = 'shooting'

    @property
    def ok(self):
        """Return True (per sample) where the solve converged."""
        return self.status == Status.OK

    @property
    def tip(self):
        """Tip pose (x, y, phi), shape ``batch + (3,)``."""
        return np.stack([self.x[..., -1], self.y[..., -1], self.phi[..., -1]], axis=-1)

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
        bad = np.count_nonzero(status != Status.OK)
        if not bad:
            return 'converged'
        kinds = sorted({Status(int(s)).name.lower() for s in status if s != Status.OK})
        return f'{bad} of {status.size} solves failed: {", ".join(kinds)}'

    def __len__(self):
        """Batch size (1 for a single solve)."""
        return int(np.size(self.status))


def _tensions(tensions):
    arr = np.asarray(tensions, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 2 or arr.ndim > 2:
        raise ValueError(f'tensions must have shape (2,) or (n, 2), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError('tensions must be finite')
    if np.any(arr < 0):
        raise ValueError('tensions must be non-negative (a tendon cannot push)')
    return arr


def _directions(directions, shape):
    if directions is None:
        return np.ones(shape)
    arr = np.broadcast_to(np.asarray(directions, dtype=float), shape)
    if not np.all(np.isin(arr, (-1.0, 1.0))):
        raise ValueError('directions must be +1 (pulling) or -1 (releasing) per tendon')
    return arr


def _constants(params, directions):
    gx, gy = params.gravity_vector
    row = np.array([params.length, params.tendon_offset, params.mass / params.length,
                    params.payload_mass, gx, gy, params.mu, params.ei_scale, 1.0, 1.0])
    k = np.repeat(row[None, :], directions.shape[0], axis=0)
    k[:, _kernel.C_S1] = directions[:, 0]
    k[:, _kernel.C_S2] = directions[:, 1]
    return k


def solve(params, tensions, *, directions=None, initial=None, method='shooting'):
    """
    Solve the static shape for measured base tensions (T1, T2) [N].

    ``tensions`` has shape (2,) or (n, 2); ``directions`` (+1 pulling, -1 releasing, per
    tendon, same shape) sets the sign of friction, eq. (1); ``initial`` is a previous result
    of the same batch shape (or a single one) used as a warm start. ``method`` is
    ``'shooting'`` (fast, compiled) or ``'functional'`` (the paper's iteration on l, Fig. 5,
    with scipy's adaptive integrator; the reference).

    Raises ValueError for bad input; a solve that fails returns a non-OK status.
    """
    if not isinstance(params, ArmParams):
        raise ValueError('params must be an ArmParams')
    if method not in METHODS:
        raise ValueError(f'method must be one of {METHODS}, got {method!r}')
    measured = _tensions(tensions)
    single = measured.ndim == 1
    measured = np.atleast_2d(measured)
    dirs = np.atleast_2d(_directions(directions, measured.shape if not single else (2,)))
    # tension_offset: the arm receives the measured tension less the bias, never below zero.
    arm = np.maximum(measured - params.tension_bias, 0.0)
    if method == 'functional':
        result = _solve_functional(params, arm, dirs)
    else:
        result = _solve_shooting(params, arm, dirs, initial)
    result = replace(result, sensor=sensor_position(params, result))
    if single:
        result = SolveResult(**{name: (value[0] if isinstance(value, np.ndarray)
                                       and name != 'X' else value)
                                for name, value in vars(result).items()})
    return result


def sensor_position(params, result):
    """Tracker sensor position (x, y): tip plus ``sensor_offset`` along the tip tangent."""
    tip = result.tip
    return tip[..., :2] + params.sensor_offset * np.stack(
        [np.cos(tip[..., 2]), np.sin(tip[..., 2])], axis=-1)


def _warm(initial, n):
    if initial is None:
        return np.full(n, np.nan), np.zeros(n)
    m0 = np.broadcast_to(np.asarray(initial.m0, dtype=float), (n,)).copy()
    slope = np.broadcast_to(np.asarray(initial.slope, dtype=float), (n,)).copy()
    ok = np.broadcast_to(np.asarray(initial.status) == Status.OK, (n,))
    m0[~ok] = np.nan
    return m0, slope


def _solve_shooting(params, arm, dirs, initial):
    n = arm.shape[0]
    nodes = params.nodes
    k = _constants(params, dirs)
    ei_c = np.asarray(params.ei.coefficients, dtype=float)
    ae_c = np.asarray(params.ae.coefficients, dtype=float)
    m_guess, slope_guess = _warm(initial, n)
    curves = np.empty((n, nodes, _kernel.N_STATE))
    info = np.empty((n, 5))
    if n == 1:
        _kernel.shoot(arm[0, 0], arm[0, 1], k[0], ei_c, ae_c, nodes, params.tolerance,
                      params.max_iterations, m_guess[0], slope_guess[0], curves[0], info[0])
    else:
        _kernel.shoot_batch(arm[:, 0], arm[:, 1], k, ei_c, ae_c, nodes, params.tolerance,
                            params.max_iterations, m_guess, slope_guess, curves, info)
    return _assemble(params, curves, info, 'shooting')


def _assemble(params, curves, info, method):
    """Build a SolveResult from node states (n, nodes, 6) and per-sample info rows."""
    X = np.linspace(0.0, params.length, params.nodes)
    status = info[:, 0].astype(np.int8)
    curves = curves.copy()
    curves[status != Status.OK] = np.nan
    x, y, phi, t1, t2, m = np.moveaxis(curves, -1, 0)
    gx, gy = params.gravity_vector
    w = params.mass / params.length * (params.length - X) + params.payload_mass
    c, s = np.cos(phi), np.sin(phi)
    n_axial = -(t1 + t2) + w * (c * gx + s * gy)
    q = w * (c * gy - s * gx)
    lam = np.sqrt(1.0 + 2.0 * n_axial / params.ae(t1 + t2))
    with np.errstate(invalid='ignore'):
        out = ~(params.ei.in_range(np.abs(t1 - t2)) & params.ae.in_range(t1 + t2)).all(axis=-1)
    out &= status == Status.OK
    return SolveResult(X=X, x=x, y=y, phi=phi, T1=t1, T2=t2, M=m, N=n_axial, Q=q, lam=lam,
                       status=status, iterations=info[:, 1].astype(int), residual=info[:, 2],
                       m0=info[:, 3], slope=info[:, 4], out_of_range=out, method=method)


def _solve_functional(params, arm, dirs):
    curves = np.empty((arm.shape[0], params.nodes, _kernel.N_STATE))
    info = np.empty((arm.shape[0], 5))
    for i in range(arm.shape[0]):
        info[i] = functional_iteration(params, arm[i], dirs[i], curves[i])
    return _assemble(params, curves, info, 'functional')


def functional_iteration(params, arm_tensions, directions, curve, rtol=1e-12, atol=1e-14):
    """
    Run the paper's Fig. 5: iterate l (here the gravity moment about the base) to a fixed point.

    Each pass integrates the ODEs with scipy's DOP853 from M(0) of eq. (30), then recomputes
    the weight's moment about the base from the new shape. Fills ``curve`` (nodes, 6) and
    returns the info row (status, iterations, residual, m0, slope).
    """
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

    m0 = -(t1 - t2) * rc                 # eq. (30) with l = 0
    status = Status.NOT_CONVERGED
    for iteration in range(1, 10 * params.max_iterations + 1):
        try:
            sol = solve_ivp(rhs, (0.0, length), [0, 0, 0, t1, t2, m0, 0, 0], method='DOP853',
                            t_eval=X, rtol=rtol, atol=atol)
        except FloatingPointError:
            curve[:] = np.nan
            return (Status.NONPHYSICAL, iteration, np.nan, m0, np.nan)
        curve[:] = sol.y[:6].T
        m0_next = -(t1 - t2) * rc - moment_of_weight(sol)     # eq. (30): -(T1-T2) Rc + l W
        # Integrating eq. (19) shows the tip residual M(L) + (T1-T2)(L) Rc is m0 - m0_next.
        residual = m0 - m0_next
        if abs(residual) <= 1e-3 * params.tolerance:
            status = Status.OK
            break
        m0 = m0_next
    return (status, iteration, residual, m0, np.nan)
