"""
Compiled shooting solver: fixed-step RK4 along X, secant iteration on M(0).

State along X: (x, y, phi, T1, T2, M); N, Q and lambda are closed forms (MODEL.md).
Everything here is plain numba on float arrays; ``solver.py`` is the public face.
"""
import math

import numba
import numpy as np

# Outcome codes (mirrored by solver.Status).
OK = 0
NOT_CONVERGED = 1
NONPHYSICAL = 2

# Layout of the constants vector.
C_L, C_RC, C_RHO0, C_MP, C_GX, C_GY, C_MU, C_EIS, C_S1, C_S2 = range(10)
N_CONST = 10
N_STATE = 6


@numba.njit(cache=True, inline='always')
def _horner(coeffs, t):
    acc = 0.0
    for c in coeffs:
        acc = acc * t + c
    return acc


@numba.njit(cache=True, inline='always')
def _rhs(X, x, y, phi, t1, t2, m, k, ei_c, ae_c, out):
    """Write d/dX of the state into ``out``; return lambda, or -1 where non-physical."""
    w = k[C_RHO0] * (k[C_L] - X) + k[C_MP]          # mass distal of X (eq. 16)
    gx = w * k[C_GX]
    gy = w * k[C_GY]
    c = math.cos(phi)
    s = math.sin(phi)
    n = -(t1 + t2) + c * gx + s * gy                 # eq. (32) generalised along X
    q = c * gy - s * gx                              # eq. (31) generalised along X
    ae = _horner(ae_c, t1 + t2)
    ei = k[C_EIS] * _horner(ei_c, abs(t1 - t2))
    if ae <= 0.0 or ei <= 0.0:
        return -1.0
    lam2 = 1.0 + 2.0 * n / ae                         # eq. (23)-(24), Green-Lagrange
    if lam2 <= 0.0:
        return -1.0
    lam = math.sqrt(lam2)
    kappa = -m / (ei * lam)                           # eq. (26)
    akappa = abs(kappa)
    dt1 = -k[C_S1] * k[C_MU] * t1 * akappa            # eq. (1)
    dt2 = -k[C_S2] * k[C_MU] * t2 * akappa
    out[0] = lam * c                                  # eq. (14)-(15)
    out[1] = lam * s
    out[2] = kappa
    out[3] = dt1
    out[4] = dt2
    out[5] = (dt2 - dt1) * k[C_RC] + lam * q          # eq. (19)
    return lam


@numba.njit(cache=True)
def integrate(m0, t1, t2, k, ei_c, ae_c, nodes, curve):
    """
    Integrate from the base with M(0) = m0, storing the state at every node.

    Returns the tip moment residual M(L) + (T1(L) - T2(L)) Rc, or NaN if non-physical.
    """
    h = k[C_L] / (nodes - 1)
    s = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    s[0] = 0.0
    s[1] = 0.0
    s[2] = 0.0
    s[3] = t1
    s[4] = t2
    s[5] = m0
    for j in range(N_STATE):
        curve[0, j] = s[j]
    for i in range(nodes - 1):
        X = i * h
        if _rhs(X, s[0], s[1], s[2], s[3], s[4], s[5], k, ei_c, ae_c, k1) < 0:
            return np.nan
        for j in range(N_STATE):
            tmp[j] = s[j] + 0.5 * h * k1[j]
        if _rhs(X + 0.5 * h, tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5],
                k, ei_c, ae_c, k2) < 0:
            return np.nan
        for j in range(N_STATE):
            tmp[j] = s[j] + 0.5 * h * k2[j]
        if _rhs(X + 0.5 * h, tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5],
                k, ei_c, ae_c, k3) < 0:
            return np.nan
        for j in range(N_STATE):
            tmp[j] = s[j] + h * k3[j]
        if _rhs(X + h, tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5],
                k, ei_c, ae_c, k4) < 0:
            return np.nan
        for j in range(N_STATE):
            s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            curve[i + 1, j] = s[j]
    return s[5] + (s[3] - s[4]) * k[C_RC]


@numba.njit(cache=True)
def shoot(t1, t2, k, ei_c, ae_c, nodes, tol, max_iter, m_guess, slope_guess, curve, info):
    """
    Solve for M(0) by secant iteration; the curve holds the last (accepted) integration.

    ``info`` receives (status, iterations, residual, m0, slope). A NaN ``m_guess`` asks for
    a cold start from the straight arm, eq. (30) with l = 0.
    """
    cold = math.isnan(m_guess)
    ei0 = k[C_EIS] * _horner(ei_c, abs(t1 - t2))
    weight = (k[C_RHO0] * k[C_L] + k[C_MP]) * math.hypot(k[C_GX], k[C_GY])
    if cold or not slope_guess > 0.0:
        # dF/dM(0) of a straight cantilever under its own weight: 1 + W L^2 / (3 EI).
        slope_guess = 1.0 + weight * k[C_L] ** 2 / (3.0 * max(ei0, 1e-12))
    if cold:
        m_a = -(t1 - t2) * k[C_RC]
    else:
        m_a = m_guess
    f_a = integrate(m_a, t1, t2, k, ei_c, ae_c, nodes, curve)
    it = 1
    slope = slope_guess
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
            m_a, f_a = m_b, f_b
            break
        if m_b != m_a and f_b != f_a:
            new_slope = (f_b - f_a) / (m_b - m_a)
            if new_slope > 0.0:
                slope = new_slope
        m_a, f_a = m_b, f_b
        if abs(f_a) <= tol:
            status = OK
    info[0] = status
    info[1] = it
    info[2] = f_a
    info[3] = m_a
    info[4] = slope


@numba.njit(cache=True, parallel=True)
def shoot_batch(t1, t2, k, ei_c, ae_c, nodes, tol, max_iter, m_guess, slope_guess,
                curves, info):
    """Run ``shoot`` for every sample; ``k`` has one row of constants per sample."""
    for i in numba.prange(t1.shape[0]):
        shoot(t1[i], t2[i], k[i], ei_c, ae_c, nodes, tol, max_iter, m_guess[i],
              slope_guess[i], curves[i], info[i])
