"""
Compiled shooting solver: fixed-step RK4 along X, secant iteration on M(0).

State along X: (x, y, phi, cos phi, sin phi, T1, T2, M). Carrying cos and sin of phi as
states keeps trigonometry out of the right-hand side; phi itself is integrated too, for
output. N, Q and lambda are closed forms (MODEL.md) and are stored at every node.
Everything here is plain numba on float arrays; ``solver.py`` is the public face.
"""
import math

import numba
import numpy as np

# Floating-point contraction and reassociation in the integrator (about 6 % faster); NaN and
# infinity semantics are kept, so the non-physical checks still see them.
FAST = {'contract', 'arcp', 'nsz', 'reassoc', 'afn'}

# Outcome codes (mirrored by solver.Status).
OK = 0
NOT_CONVERGED = 1
NONPHYSICAL = 2
UNRESOLVED = 3       # a root on which the RK4 frame left the rotations: the grid is too coarse

# Layout of the constants vector.
(C_L, C_RC, C_RHO0, C_MP, C_GX, C_GY, C_MU, C_EIS, C_S1, C_S2, C_SENSOR, C_EI_LO, C_EI_HI,
 C_AE_LO, C_AE_HI) = range(15)
N_CONST = 15
# Integrated states.
S_X, S_Y, S_PHI, S_C, S_S, S_T1, S_T2, S_M = range(8)
N_STATE = 8
# Columns of a stored curve: the states, then the closed forms N, Q, lambda.
K_N, K_Q, K_LAM = 8, 9, 10
N_CURVE = 11
# Columns of the per-sample info row.
I_STATUS, I_ITER, I_RESIDUAL, I_M0, I_SLOPE, I_OUT_OF_RANGE, I_SENSOR_X, I_SENSOR_Y = range(8)
N_INFO = 8
# |tangent|^2 - 1 of the RK4 frame beyond which a curl is too tight for the grid (both kernels).
FRAME_DRIFT_MAX = 1e-2


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _horner(coeffs, t):
    acc = 0.0
    for c in coeffs:
        acc = acc * t + c
    return acc


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _sample(X, z, k):
    """Return (distal weight gx, gy, cos, sin, T1, T2, N, Q) at arc length X, state z."""
    w = k[C_RHO0] * (k[C_L] - X) + k[C_MP]          # mass distal of X (eq. 16)
    gx = w * k[C_GX]
    gy = w * k[C_GY]
    c = z[S_C]
    s = z[S_S]
    t1 = z[S_T1]
    t2 = z[S_T2]
    n = -(t1 + t2) + c * gx + s * gy                 # eq. (32) generalised along X
    q = c * gy - s * gx                              # eq. (31) generalised along X
    return gx, gy, c, s, t1, t2, n, q


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _rhs(X, z, k, ei_c, ae_c, out):
    """
    Write d/dX of the state ``z`` into ``out`` and return lambda (-1 if non-physical).

    ``out`` may be None-like storage of length >= N_STATE; columns past it are not touched.
    """
    gx, gy, c, s, t1, t2, n, q = _sample(X, z, k)
    ae = _horner(ae_c, t1 + t2)
    ei = k[C_EIS] * _horner(ei_c, abs(t1 - t2))
    if ae <= 0.0 or ei <= 0.0:
        return -1.0
    lam2 = 1.0 + 2.0 * n / ae                         # eq. (23)-(24), Green-Lagrange
    if lam2 <= 0.0:
        return -1.0
    lam = math.sqrt(lam2)
    kappa = -z[S_M] / (ei * lam)                      # eq. (26)
    akappa = abs(kappa)
    dt1 = -k[C_S1] * k[C_MU] * t1 * akappa            # eq. (1)
    dt2 = -k[C_S2] * k[C_MU] * t2 * akappa
    _rates(c, s, lam, kappa, dt1, dt2, q, k, out)
    return lam


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _rates(c, s, lam, kappa, dt1, dt2, q, k, out):
    """Write the state derivatives from the closed forms at a sample."""
    out[S_X] = lam * c                                # eq. (14)-(15)
    out[S_Y] = lam * s
    out[S_PHI] = kappa
    out[S_C] = -s * kappa
    out[S_S] = c * kappa
    out[S_T1] = dt1
    out[S_T2] = dt2
    out[S_M] = (dt2 - dt1) * k[C_RC] + lam * q        # eq. (19)


@numba.njit(cache=True, inline='always')
def _store(z, curve, i):
    for j in range(N_STATE):
        curve[i, j] = z[j]


@numba.njit(cache=True, fastmath=FAST)
def integrate(m0, t1, t2, k, ei_c, ae_c, nodes, curve):
    """
    Integrate from the base with M(0) = m0, storing every node in ``curve``.

    Returns the tip moment residual M(L) + (T1(L) - T2(L)) Rc, or NaN if non-physical.
    """
    h = k[C_L] / (nodes - 1)
    z = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    z[S_X] = 0.0
    z[S_Y] = 0.0
    z[S_PHI] = 0.0
    z[S_C] = 1.0
    z[S_S] = 0.0
    z[S_T1] = t1
    z[S_T2] = t2
    z[S_M] = m0
    for i in range(nodes - 1):
        X = i * h
        if _rhs(X, z, k, ei_c, ae_c, k1) < 0:
            return np.nan
        _store(z, curve, i)
        for j in range(N_STATE):
            tmp[j] = z[j] + 0.5 * h * k1[j]
        if _rhs(X + 0.5 * h, tmp, k, ei_c, ae_c, k2) < 0:
            return np.nan
        for j in range(N_STATE):
            tmp[j] = z[j] + 0.5 * h * k2[j]
        if _rhs(X + 0.5 * h, tmp, k, ei_c, ae_c, k3) < 0:
            return np.nan
        for j in range(N_STATE):
            tmp[j] = z[j] + h * k3[j]
        if _rhs(X + h, tmp, k, ei_c, ae_c, k4) < 0:
            return np.nan
        for j in range(N_STATE):
            z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    _store(z, curve, nodes - 1)
    return z[S_M] + (z[S_T1] - z[S_T2]) * k[C_RC]


@numba.njit(cache=True)
def _resolved(curve, nodes):
    """
    Return True if (cos, sin) stayed a unit vector along ``curve`` (within FRAME_DRIFT_MAX).

    RK4 keeps it one only while the grid resolves the bend (|kappa| h small). Beyond that it
    shrinks, then grows, and a zero residual there is not a solution of the arm: its shape is
    off by more than the grid's error, or a spiral. More ``nodes`` resolve it.
    """
    for i in range(nodes):
        if not abs(curve[i, S_C] ** 2 + curve[i, S_S] ** 2 - 1.0) <= FRAME_DRIFT_MAX:
            return False
    return True


@numba.njit(cache=True)
def shoot(t1, t2, k, ei_c, ae_c, nodes, tol, max_iter, m_guess, slope_guess, curve, info):
    """
    Solve for M(0) by secant iteration; ``curve`` holds the accepted integration.

    ``info`` receives the I_* columns. A NaN ``m_guess`` asks for a cold start from the
    straight arm, eq. (30) with l = 0.
    """
    cold = math.isnan(m_guess)
    ei0 = k[C_EIS] * _horner(ei_c, abs(t1 - t2))
    weight = (k[C_RHO0] * k[C_L] + k[C_MP]) * math.hypot(k[C_GX], k[C_GY])
    slope = slope_guess
    if cold or not slope > 0.0:
        # dF/dM(0) of a straight cantilever under its own weight: 1 + W L^2 / (3 EI).
        slope = 1.0 + weight * k[C_L] ** 2 / (3.0 * max(ei0, 1e-12))
    m_a = -(t1 - t2) * k[C_RC] if cold else m_guess
    f_a = integrate(m_a, t1, t2, k, ei_c, ae_c, nodes, curve)
    it = 1
    status = NOT_CONVERGED
    if math.isnan(f_a):
        status = NONPHYSICAL
    elif abs(f_a) <= tol:
        status = OK
    while status == NOT_CONVERGED and it < max_iter:
        m_b = m_a - f_a / slope
        f_b = integrate(m_b, t1, t2, k, ei_c, ae_c, nodes, curve)
        it += 1
        if math.isnan(f_b):
            status = NONPHYSICAL
        elif m_b != m_a and f_b != f_a:
            new_slope = (f_b - f_a) / (m_b - m_a)
            if new_slope > 0.0:
                slope = new_slope
        m_a, f_a = m_b, f_b
        if status == NOT_CONVERGED and abs(f_a) <= tol:
            status = OK
    if status == OK and not _resolved(curve, nodes):
        status = UNRESOLVED
    info[I_STATUS] = status
    info[I_ITER] = it
    info[I_RESIDUAL] = f_a
    info[I_M0] = m_a
    info[I_SLOPE] = slope
    finish(curve, k, ae_c, nodes, info)


@numba.njit(cache=True)
def finish(curve, k, ae_c, nodes, info):
    """
    Fill the outputs that follow from a solved curve, or NaN the curve if it failed.

    Adds N, Q and lambda at every node (closed forms), sets the tracker sensor position
    (tip plus sensor_offset along the tangent) and flags stiffness-law arguments (local
    |T1 - T2| and T1 + T2) outside their calibrated ranges.
    """
    if info[I_STATUS] != OK:
        curve[:, :] = np.nan
        info[I_OUT_OF_RANGE] = 0.0
        info[I_SENSOR_X] = np.nan
        info[I_SENSOR_Y] = np.nan
        return
    out = 0.0
    slack = 1e-9
    h = k[C_L] / (nodes - 1)
    for i in range(nodes):
        w = k[C_RHO0] * (k[C_L] - i * h) + k[C_MP]
        gx = w * k[C_GX]
        gy = w * k[C_GY]
        # RK4 keeps cos^2 + sin^2 = 1 only to O(h^4): report the unit tangent and the angle
        # it makes (on the branch of the integrated phi), so phi, N and Q agree exactly.
        norm = math.hypot(curve[i, S_C], curve[i, S_S])
        c = curve[i, S_C] / norm
        s = curve[i, S_S] / norm
        curve[i, S_C] = c
        curve[i, S_S] = s
        turn = math.atan2(s, c) - curve[i, S_PHI]
        curve[i, S_PHI] += turn - 2.0 * math.pi * round(turn / (2.0 * math.pi))
        drive = abs(curve[i, S_T1] - curve[i, S_T2])
        axial = curve[i, S_T1] + curve[i, S_T2]
        n = -axial + c * gx + s * gy
        curve[i, K_N] = n
        curve[i, K_Q] = c * gy - s * gx
        curve[i, K_LAM] = math.sqrt(1.0 + 2.0 * n / _horner(ae_c, axial))
        if (drive < k[C_EI_LO] - slack or drive > k[C_EI_HI] + slack or
                axial < k[C_AE_LO] - slack or axial > k[C_AE_HI] + slack):
            out = 1.0
    tip = curve[nodes - 1]
    info[I_OUT_OF_RANGE] = out
    info[I_SENSOR_X] = tip[S_X] + k[C_SENSOR] * tip[S_C]
    info[I_SENSOR_Y] = tip[S_Y] + k[C_SENSOR] * tip[S_S]


@numba.njit(cache=True, parallel=True)
def shoot_batch(t1, t2, k, ei_c, ae_c, nodes, tol, max_iter, m_guess, slope_guess, order,
                chunks, curves, info):
    """
    Run ``shoot`` for every sample, in ``order``, split into ``chunks`` parallel runs.

    Within a run, a sample without its own warm start (NaN ``m_guess``) continues from the
    converged previous sample of the run: ``order`` sorts neighbours close together.
    """
    n = t1.shape[0]
    for c in numba.prange(chunks):
        start = c * n // chunks
        stop = (c + 1) * n // chunks
        # The last two converged samples: bending drive d = T1 - T2 and l W = M(0) + d Rc
        # (eq. 30), extrapolated linearly in d to predict the next M(0).
        d1, lw1, d2, lw2 = np.nan, np.nan, np.nan, np.nan
        s_prev = 0.0
        for j in range(start, stop):
            i = order[j]
            m0 = m_guess[i]
            s0 = slope_guess[i]
            d = t1[i] - t2[i]
            rc = k[i, C_RC]
            if math.isnan(m0) and not math.isnan(lw2):
                lw = lw2
                if not math.isnan(lw1) and abs(d2 - d1) > 1e-9:
                    lw += (lw2 - lw1) / (d2 - d1) * (d - d2)
                m0 = -d * rc + lw
                s0 = s_prev
            shoot(t1[i], t2[i], k[i], ei_c, ae_c, nodes, tol, max_iter, m0, s0, curves[i],
                  info[i])
            if info[i, I_STATUS] == OK:
                if d != d2:
                    d1, lw1 = d2, lw2
                d2, lw2 = d, info[i, I_M0] + d * rc
                s_prev = info[i, I_SLOPE]
            else:
                d1, lw1, d2, lw2 = np.nan, np.nan, np.nan, np.nan
