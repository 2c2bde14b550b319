"""
Tangent-linear (forward sensitivity) twin of the shooting kernel in ``_kernel.py``.

Along with the state z(X) it integrates D(X) = dz/dp for p = (T1(0), T2(0), M(0)) by the
same RK4 steps, so D is the exact derivative of the discrete solution (RK methods commute
with differentiation). The tensions enter only as initial states, so D(0) is the identity
on (S_T1, S_T2, S_M). The shooting unknown M(0) is eliminated by the implicit-function
theorem on the tip residual F = M(L) + (T1 - T2)(L) Rc:  dM(0)/dTi = -F_Ti / F_M0.
"""
import math

import numba
import numpy as np

from softarm_model.model._kernel import (_rates, _resolved, _sample, C_EIS, C_L, C_MU, C_RC,
                                         C_S1, C_S2, FAST, N_STATE, NONPHYSICAL, NOT_CONVERGED,
                                         OK, S_C, S_M, S_PHI, S_S, S_T1, S_T2, S_X, S_Y,
                                         UNRESOLVED)

# Tangent columns: one per base tension, then the shooting unknown M(0).
P_M0 = S_T2 - S_T1 + 1
N_PARAM = P_M0 + 1
# Rows of the tip outputs (x, y, phi) and columns of the info row.
TIP_ROWS = 3
J_STATUS, J_ITER, J_RESIDUAL, J_M0, J_SLOPE = range(5)
N_JINFO = 5


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _horner_d(coeffs, t):
    """Return p(t) and p'(t)."""
    p = 0.0
    dp = 0.0
    for c in coeffs:
        dp = dp * t + p
        p = p * t + c
    return p, dp


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _rhs_tangent(X, z, D, k, ei_c, ae_c, out, dout):
    """Write dz/dX into ``out`` and dD/dX = (d rhs / dz) D into ``dout``; -1 if non-physical."""
    gx, gy, c, s, t1, t2, n, q = _sample(X, z, k)   # eq. (16), (31)-(32) along X
    ae, dae = _horner_d(ae_c, t1 + t2)
    drive = t1 - t2
    ei0, dei0 = _horner_d(ei_c, abs(drive))
    ei = k[C_EIS] * ei0
    if drive > 0.0:
        dei_dd = k[C_EIS] * dei0
    elif drive < 0.0:
        dei_dd = -k[C_EIS] * dei0
    else:
        dei_dd = 0.0
    if ae <= 0.0 or ei <= 0.0:
        return -1.0
    lam2 = 1.0 + 2.0 * n / ae                         # eq. (23)-(24)
    if lam2 <= 0.0:
        return -1.0
    lam = math.sqrt(lam2)
    kappa = -z[S_M] / (ei * lam)                      # eq. (26)
    akappa = abs(kappa)
    sk = 1.0 if kappa > 0.0 else (-1.0 if kappa < 0.0 else 0.0)
    f1 = -k[C_S1] * k[C_MU]
    f2 = -k[C_S2] * k[C_MU]
    dt1 = f1 * t1 * akappa                            # eq. (1)
    dt2 = f2 * t2 * akappa
    _rates(c, s, lam, kappa, dt1, dt2, q, k, out)     # eq. (14)-(15), (19)
    inv_eil = 1.0 / (ei * lam)
    for p in range(N_PARAM):
        dc = D[S_C, p]
        ds = D[S_S, p]
        d1 = D[S_T1, p]
        d2 = D[S_T2, p]
        dn = -(d1 + d2) + gx * dc + gy * ds
        dq = gy * dc - gx * ds
        dae_p = dae * (d1 + d2)
        dei_p = dei_dd * (d1 - d2)
        dlam = (dn - n * dae_p / ae) / (ae * lam)
        dkap = (-D[S_M, p] - kappa * (dei_p * lam + ei * dlam)) * inv_eil
        dak = sk * dkap
        ddt1 = f1 * (d1 * akappa + t1 * dak)
        ddt2 = f2 * (d2 * akappa + t2 * dak)
        dout[S_X, p] = dlam * c + lam * dc
        dout[S_Y, p] = dlam * s + lam * ds
        dout[S_PHI, p] = dkap
        dout[S_C, p] = -(ds * kappa + s * dkap)
        dout[S_S, p] = dc * kappa + c * dkap
        dout[S_T1, p] = ddt1
        dout[S_T2, p] = ddt2
        dout[S_M, p] = (ddt2 - ddt1) * k[C_RC] + dlam * q + lam * dq
    return lam


@numba.njit(cache=True, fastmath=FAST)
def integrate_tangent(m0, t1, t2, k, ei_c, ae_c, nodes, curve, dcurve, dres):
    """
    Integrate state and tangents from the base with M(0) = m0, storing every node.

    ``curve`` (nodes, N_STATE) and ``dcurve`` (nodes, N_STATE, N_PARAM) receive z and D;
    ``dres`` (N_PARAM) the derivative of the tip residual. Returns the residual (NaN if
    non-physical).
    """
    h = k[C_L] / (nodes - 1)
    z = np.zeros(N_STATE)
    D = np.zeros((N_STATE, N_PARAM))
    tmp = np.empty(N_STATE)
    dtmp = np.empty((N_STATE, N_PARAM))
    ks = np.empty((4, N_STATE))
    dks = np.empty((4, N_STATE, N_PARAM))
    z[S_C] = 1.0
    z[S_T1] = t1
    z[S_T2] = t2
    z[S_M] = m0
    D[S_T1, 0] = 1.0
    D[S_T2, 1] = 1.0
    D[S_M, P_M0] = 1.0
    weights = (0.5, 0.5, 1.0)
    for i in range(nodes - 1):
        X = i * h
        curve[i, :] = z
        dcurve[i, :, :] = D
        if _rhs_tangent(X, z, D, k, ei_c, ae_c, ks[0], dks[0]) < 0:
            return np.nan
        for stage in range(3):
            a = weights[stage] * h
            for j in range(N_STATE):
                tmp[j] = z[j] + a * ks[stage, j]
                for p in range(N_PARAM):
                    dtmp[j, p] = D[j, p] + a * dks[stage, j, p]
            if _rhs_tangent(X + a, tmp, dtmp, k, ei_c, ae_c, ks[stage + 1],
                            dks[stage + 1]) < 0:
                return np.nan
        for j in range(N_STATE):
            z[j] += h / 6.0 * (ks[0, j] + 2.0 * ks[1, j] + 2.0 * ks[2, j] + ks[3, j])
            for p in range(N_PARAM):
                D[j, p] += h / 6.0 * (dks[0, j, p] + 2.0 * dks[1, j, p] + 2.0 * dks[2, j, p] +
                                      dks[3, j, p])
    curve[nodes - 1, :] = z
    dcurve[nodes - 1, :, :] = D
    for p in range(N_PARAM):
        dres[p] = D[S_M, p] + (D[S_T1, p] - D[S_T2, p]) * k[C_RC]
    return z[S_M] + (z[S_T1] - z[S_T2]) * k[C_RC]


@numba.njit(cache=True)
def eliminate(curve, dcurve, dres, nodes, total):
    """
    Fill ``total`` (nodes, N_STATE, P_M0) with dz/dTi along the solved curve.

    The implicit-function correction: dz/dTi = D_Ti + D_M0 dM(0)/dTi, with
    dM(0)/dTi = -F_Ti / F_M0 from the tip residual F.
    """
    for p in range(P_M0):
        dm = -dres[p] / dres[P_M0]
        for i in range(nodes):
            for j in range(N_STATE):
                total[i, j, p] = dcurve[i, j, p] + dcurve[i, j, P_M0] * dm


@numba.njit(cache=True)
def tip_outputs(curve, total, nodes, tip, jac):
    """
    Tip pose (x, y, phi) as ``solve`` reports it and its derivative (TIP_ROWS, P_M0).

    ``solve`` reports phi as the angle of the normalised tangent (c, s) on the branch of the
    integrated phi, so d phi = (c ds - s dc) / (c^2 + s^2).
    """
    z = curve[nodes - 1]
    c = z[S_C]
    s = z[S_S]
    r2 = c * c + s * s
    turn = math.atan2(s, c) - z[S_PHI]
    tip[0] = z[S_X]
    tip[1] = z[S_Y]
    tip[2] = z[S_PHI] + turn - 2.0 * math.pi * round(turn / (2.0 * math.pi))
    for p in range(P_M0):
        d = total[nodes - 1, :, p]
        jac[0, p] = d[S_X]
        jac[1, p] = d[S_Y]
        jac[2, p] = (c * d[S_S] - s * d[S_C]) / r2


@numba.njit(cache=True)
def shoot_tangent(t1, t2, k, ei_c, ae_c, nodes, tol, max_iter, m_guess, curve, dcurve, total,
                  tip, jac, info):
    """
    Solve for M(0) by Newton with the exact slope F_M0, then fill the tip and its Jacobian.

    The same discrete equations as ``_kernel.shoot``; a NaN ``m_guess`` starts cold from the
    straight arm, eq. (30) with l = 0. ``info`` receives the J_* columns.
    """
    dres = np.empty(N_PARAM)
    m_a = -(t1 - t2) * k[C_RC] if math.isnan(m_guess) else m_guess
    status = NOT_CONVERGED
    it = 0
    f_a = np.nan
    while it < max_iter:
        f_a = integrate_tangent(m_a, t1, t2, k, ei_c, ae_c, nodes, curve, dcurve, dres)
        it += 1
        if math.isnan(f_a) or not dres[P_M0] > 0.0:
            status = NONPHYSICAL
            break
        if abs(f_a) <= tol:
            status = OK
            break
        m_a -= f_a / dres[P_M0]
    if status == OK and not _resolved(curve, nodes):
        status = UNRESOLVED               # as _kernel.shoot: the grid does not follow the bend
    info[J_STATUS] = status
    info[J_ITER] = it
    info[J_RESIDUAL] = f_a
    info[J_M0] = m_a
    info[J_SLOPE] = dres[P_M0]
    if status != OK:
        tip[:] = np.nan
        jac[:, :] = np.nan
        return
    eliminate(curve, dcurve, dres, nodes, total)
    tip_outputs(curve, total, nodes, tip, jac)


@numba.njit(cache=True)
def tip_sensitivity(m0, t1, t2, k, ei_c, ae_c, nodes, passes, jac):
    """
    Fill ``jac`` (TIP_ROWS, P_M0) with d(x, y, phi)_tip / dTi at the solved M(0) = m0.

    ``passes`` (P_M0) is d T_arm / d T_measured per tendon (the tension_offset clamp).
    Returns False if the integration is non-physical.
    """
    curve = np.empty((nodes, N_STATE))
    dcurve = np.empty((nodes, N_STATE, N_PARAM))
    dres = np.empty(N_PARAM)
    if math.isnan(integrate_tangent(m0, t1, t2, k, ei_c, ae_c, nodes, curve, dcurve, dres)):
        return False
    total = np.empty((1, N_STATE, P_M0))
    eliminate(curve[nodes - 1:], dcurve[nodes - 1:], dres, 1, total)
    tip = np.empty(TIP_ROWS)
    tip_outputs(curve[nodes - 1:], total, 1, tip, jac)
    for p in range(P_M0):
        for r in range(TIP_ROWS):
            jac[r, p] *= passes[p]
    return True
