"""
Compiled spatial shooting solver: fixed-grid RK4 along X, Broyden on the base moment.

State along X (docs/model3d.md): position p (3), rotation R of the cross-section frame
(3 x 3, row-major, integrated as a matrix so that RK4 of a planar bend is exactly the planar
kernel's RK4 of (cos phi, sin phi)), total section moment m about the centroid in the base
frame (3; backbone plus tendons, the distal part acting on the proximal one) and the tendon
tensions (n). The total section force is the distal weight, a closed form, so the only base
unknowns are m(0); the tip condition is m(L) = 0. Sample-point data (section factors,
distal mass, tendon offsets) come precomputed on the grid and its midpoints.
"""
import math

import numba
import numpy as np

# One status code set and one float policy for both kernels (and one polynomial evaluator).
from softarm_model.model._kernel import (_horner, FAST, FRAME_DRIFT_MAX, NONPHYSICAL,
                                         NOT_CONVERGED, OK, UNRESOLVED)

# Constants vector.
C_GX, C_GY, C_GZ, C_MU, C_EIS, C_SENSOR, C_EI_LO, C_EI_HI, C_AE_LO, C_AE_HI = range(10)
N_CONST = 10
# States.
S_P = 0
S_R = 3
S_M = 12
S_T = 15
# Extra curve columns after the states (offsets from 15 + tendons).
E_QW, E_QX, E_QY, E_QZ, E_N, E_LAM, E_MB = 0, 1, 2, 3, 4, 5, 6
N_EXTRA = 9
# Info row.
I_STATUS, I_ITER, I_RESIDUAL = 0, 1, 2
I_M0 = 3          # 3 entries
I_JAC = 6         # 9 entries, row-major
I_OUT_OF_RANGE = 15
I_SENSOR = 16     # 3 entries
N_INFO = 19
CONTINUATION_MIN_STEP = 1.0 / 64.0   # smallest share of the tensions a stage may add
COLD_ITERATIONS = 15                 # a start from the straight arm before continuation


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _loads(j, i, z, d, act, cth, sth):
    """
    Return the tendon loads at sample j of step i.

    (sum T, moment y, moment z, bending drive, |moment|, mean offset of the attached tendons
    (1 if none)).
    """
    total = 0.0
    my = 0.0
    mz = 0.0
    dsum = 0.0
    count = 0
    for k in range(cth.shape[0]):
        if act[k, i] > 0.0:
            tk = z[S_T + k]
            dk = d[k, j]
            total += tk
            my += tk * dk * sth[k]           # d e_r x e_x = d (0, sin, -cos) per tendon
            mz -= tk * dk * cth[k]
            dsum += dk
            count += 1
    mag = math.sqrt(my * my + mz * mz)
    drive = 0.0
    dbar = 1.0
    if count > 0:
        dbar = dsum / count
        drive = mag / dbar                   # |moment| / offset
    return total, my, mz, drive, mag, dbar


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _axial(j, z, w, kc, total):
    """Return the distal weight G (3) at sample j and the axial force N = G.t - sum T."""
    gx = w[j] * kc[C_GX]                      # distal weight G(X) (eq. 16 generalised)
    gy = w[j] * kc[C_GY]
    gz = w[j] * kc[C_GZ]
    return gx, gy, gz, gx * z[S_R] + gy * z[S_R + 3] + gz * z[S_R + 6] - total   # eq. (32)


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _rhs(j, i, z, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c, out):
    """Write dz/dX into ``out``; return lambda, or -1 where non-physical."""
    total, my, mz, drive, _, _ = _loads(j, i, z, d, act, cth, sth)
    gx, gy, gz, n = _axial(j, z, w, kc, total)
    ae = fae[j] * _horner(ae_c, total)        # eq. (36) on the axial drive
    law = _horner(ei_c, drive)                # eq. (35) on the bending drive
    ei = kc[C_EIS] * fei[j] * law
    gj = fgj[j] * law
    if ae <= 0.0 or ei <= 0.0 or gj <= 0.0:
        return -1.0
    lam2 = 1.0 + 2.0 * n / ae                 # eq. (23)-(24), Green-Lagrange
    if lam2 <= 0.0:
        return -1.0
    lam = math.sqrt(lam2)
    u0, u1, u2 = _curvature(z, my, mz, ei, gj, lam)
    _rates(i, z, lam, u0, u1, u2, gx, gy, gz, kc, act, dirs, out)
    return lam


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _curvature(z, my, mz, ei, gj, lam):
    """Return the section-frame curvature u from m = K lambda u (eq. 26 in 3-D)."""
    m0 = z[S_M]
    m1 = z[S_M + 1]
    m2 = z[S_M + 2]
    # Backbone moment in the section frame: R^T m minus the tendons' moment about the axis.
    b0 = z[S_R] * m0 + z[S_R + 3] * m1 + z[S_R + 6] * m2
    b1 = z[S_R + 1] * m0 + z[S_R + 4] * m1 + z[S_R + 7] * m2 - my
    b2 = z[S_R + 2] * m0 + z[S_R + 5] * m1 + z[S_R + 8] * m2 - mz
    return b0 / (gj * lam), b1 / (ei * lam), b2 / (ei * lam)


@numba.njit(cache=True, fastmath=FAST, inline='always')
def _rates(i, z, lam, u0, u1, u2, gx, gy, gz, kc, act, dirs, out):
    """Write p', R', m' and the tensions' T' into ``out``; return the bending |u|."""
    px = lam * z[S_R]                         # p' = lambda R e_x (eq. 14-15)
    py = lam * z[S_R + 3]
    pz = lam * z[S_R + 6]
    out[S_P] = px
    out[S_P + 1] = py
    out[S_P + 2] = pz
    for a in range(3):                        # R' = R u^
        r0 = z[S_R + 3 * a]
        r1 = z[S_R + 3 * a + 1]
        r2 = z[S_R + 3 * a + 2]
        out[S_R + 3 * a] = r1 * u2 - r2 * u1
        out[S_R + 3 * a + 1] = r2 * u0 - r0 * u2
        out[S_R + 3 * a + 2] = r0 * u1 - r1 * u0
    out[S_M] = -(py * gz - pz * gy)           # m' = -p' x G (eq. 19 in 3-D)
    out[S_M + 1] = -(pz * gx - px * gz)
    out[S_M + 2] = -(px * gy - py * gx)
    bend = math.sqrt(u1 * u1 + u2 * u2)
    for k in range(dirs.shape[0]):            # eq. (1), each tendon its own direction
        out[S_T + k] = -dirs[k] * kc[C_MU] * z[S_T + k] * bend * act[k, i]
    return bend


@numba.njit(cache=True, fastmath=FAST)
def integrate(m_base, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
              curve, res, work):
    """
    Integrate from the base with m(0) = ``m_base``; write m(L) into ``res``; False if bad.

    ``work`` is scratch of shape (6, states).
    """
    ns = S_T + cth.shape[0]
    z = work[0]
    tmp = work[1]
    k1 = work[2]
    k2 = work[3]
    k3 = work[4]
    k4 = work[5]
    for c in range(S_T):
        z[c] = 0.0
    z[S_R] = 1.0
    z[S_R + 4] = 1.0
    z[S_R + 8] = 1.0
    for c in range(3):
        z[S_M + c] = m_base[c]
    for k in range(cth.shape[0]):
        z[S_T + k] = tensions[k]
    nodes = X.shape[0]
    for i in range(nodes - 1):
        h = X[i + 1] - X[i]
        for c in range(ns):
            curve[i, c] = z[c]
        if _rhs(2 * i, i, z, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
                k1) < 0:
            return False
        for c in range(ns):
            tmp[c] = z[c] + 0.5 * h * k1[c]
        if _rhs(2 * i + 1, i, tmp, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
                k2) < 0:
            return False
        for c in range(ns):
            tmp[c] = z[c] + 0.5 * h * k2[c]
        if _rhs(2 * i + 1, i, tmp, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
                k3) < 0:
            return False
        for c in range(ns):
            tmp[c] = z[c] + h * k3[c]
        if _rhs(2 * i + 2, i, tmp, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
                k4) < 0:
            return False
        for c in range(ns):
            z[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])
    for c in range(ns):
        curve[nodes - 1, c] = z[c]
    for c in range(3):
        res[c] = z[S_M + c]
    return True


@numba.njit(cache=True)
def _solve3(a, b, out):
    """Solve the 3 x 3 system a x = b (a row-major, 9); False if singular."""
    c00 = a[4] * a[8] - a[5] * a[7]
    c01 = a[5] * a[6] - a[3] * a[8]
    c02 = a[3] * a[7] - a[4] * a[6]
    det = a[0] * c00 + a[1] * c01 + a[2] * c02
    if not abs(det) > 1e-300:
        return False
    inv = 1.0 / det
    out[0] = inv * (c00 * b[0] + (a[2] * a[7] - a[1] * a[8]) * b[1] +
                    (a[1] * a[5] - a[2] * a[4]) * b[2])
    out[1] = inv * (c01 * b[0] + (a[0] * a[8] - a[2] * a[6]) * b[1] +
                    (a[2] * a[3] - a[0] * a[5]) * b[2])
    out[2] = inv * (c02 * b[0] + (a[1] * a[6] - a[0] * a[7]) * b[1] +
                    (a[0] * a[4] - a[1] * a[3]) * b[2])
    return True


@numba.njit(cache=True)
def _resolved(curve):
    """
    Return True if R stayed a rotation along ``curve`` (|R e_x|^2 - 1 within FRAME_DRIFT_MAX).

    RK4 keeps R a rotation only while the grid resolves the bend (|u| h small). A curl too
    tight for the grid shrinks or grows R, and m(L) = 0 can then hold on a shape that is not
    a solution (off by more than the grid's error, or a spiral of a thin distal end): such a
    root is UNRESOLVED.
    """
    for i in range(curve.shape[0]):
        t2 = curve[i, S_R] ** 2 + curve[i, S_R + 3] ** 2 + curve[i, S_R + 6] ** 2
        if not abs(t2 - 1.0) <= FRAME_DRIFT_MAX:
            return False
    return True


@numba.njit(cache=True)
def _norm_inf(v):
    return max(abs(v[0]), abs(v[1]), abs(v[2]))


@numba.njit(cache=True)
def _fd_jacobian(x, f, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
                 scratch, jac, work):
    """Forward-difference d m(L) / d m(0) at ``x`` (residual ``f``); False if not possible."""
    x_fd = np.empty(3)
    f_fd = np.empty(3)
    step = 1e-7 * max(1e-3, _norm_inf(x))
    for col in range(3):
        for c in range(3):
            x_fd[c] = x[c]
        x_fd[col] += step
        sign = 1.0
        if not integrate(x_fd, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs,
                         ei_c, ae_c, scratch, f_fd, work):
            x_fd[col] -= 2.0 * step
            sign = -1.0
            if not integrate(x_fd, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs,
                             ei_c, ae_c, scratch, f_fd, work):
                return False
        for r in range(3):
            jac[3 * r + col] = sign * (f_fd[r] - f[r]) / step
    return True


@numba.njit(cache=True)
def _newton(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, tol,
            max_iter, x, jac, curve, scratch, f, work):
    """
    Damped Broyden iteration on m(0) from ``x`` (in place); return (status, iterations).

    Each step halves until the residual falls; a poor step or a failed line search
    rebuilds the Jacobian by finite differences. ``curve`` ends at the accepted ``x``.
    """
    ft = np.empty(3)
    xt = np.empty(3)
    dx = np.empty(3)
    rhs = np.empty(3)
    it = 1
    if not integrate(x, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c,
                     ae_c, curve, f, work):
        return NONPHYSICAL, it
    if _norm_inf(f) <= tol:
        return (OK if _resolved(curve) else UNRESOLVED), it
    fresh = False           # jac was just rebuilt at x
    at_x = True             # curve holds the integration at x
    while it < max_iter:
        for c in range(3):
            rhs[c] = -f[c]
        accepted = False
        if _solve3(jac, rhs, dx):
            alpha = 1.0
            for _ in range(8):
                for c in range(3):
                    xt[c] = x[c] + alpha * dx[c]
                it += 1
                good = integrate(xt, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth,
                                 dirs, ei_c, ae_c, curve, ft, work)
                at_x = False
                if good and _norm_inf(ft) < _norm_inf(f):
                    accepted = True
                    break
                if it >= max_iter:
                    break
                alpha *= 0.5
        if accepted:
            at_x = True
            poor = _norm_inf(ft) > 0.5 * _norm_inf(f)
            # Good Broyden update with the step taken: J += (df - J s) s^T / (s . s).
            ss = 0.0
            for c in range(3):
                ss += (xt[c] - x[c]) ** 2
            if ss > 0.0:
                for r in range(3):
                    js = 0.0
                    for c in range(3):
                        js += jac[3 * r + c] * (xt[c] - x[c])
                    corr = (ft[r] - f[r] - js) / ss
                    for c in range(3):
                        jac[3 * r + c] += corr * (xt[c] - x[c])
            for c in range(3):
                x[c] = xt[c]
                f[c] = ft[c]
            fresh = False
            if _norm_inf(f) <= tol:
                return (OK if _resolved(curve) else UNRESOLVED), it
            if poor and it + 3 < max_iter:
                it += 3
                if _fd_jacobian(x, f, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth,
                                dirs, ei_c, ae_c, scratch, jac, work):
                    fresh = True
            continue
        # A singular matrix or a failed line search: rebuild it by finite differences, once.
        if fresh or it + 3 >= max_iter:
            break
        it += 3
        if not _fd_jacobian(x, f, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs,
                            ei_c, ae_c, scratch, jac, work):
            break
        fresh = True
    if not at_x:
        integrate(x, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c,
                  curve, f, work)
    return NOT_CONVERGED, it


@numba.njit(cache=True)
def _cold_jacobian(tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, jac):
    """Cantilever estimate: 1 in torsion, 1 + W L^2 / (3 EI) in bending."""
    z = np.zeros(S_T + cth.shape[0])
    z[S_T:] = tensions
    drive = _loads(0, 0, z, d, act, cth, sth)[3]
    ei0 = kc[C_EIS] * fei[0] * _horner(ei_c, drive)
    g = math.sqrt(kc[C_GX] ** 2 + kc[C_GY] ** 2 + kc[C_GZ] ** 2)
    length = X[X.shape[0] - 1]
    c = w[0] * g * length ** 2 / (3.0 * max(ei0, 1e-12))
    jac[:] = 0.0
    jac[0] = 1.0
    jac[4] = 1.0 + c
    jac[8] = 1.0 + c


@numba.njit(cache=True)
def _continuation(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, tol,
                  max_iter, x, jac, curve, scratch, f, work):
    """
    Solve by continuation in the tensions from the straight arm; return (status, iterations).

    Stages of a quarter of the tensions, each from the last solved one extrapolated along the
    path (the two last solved stages), with its Jacobian; a stage that fails is halved (down
    to 1/64), a stage that succeeds lets the next one grow back.
    """
    n = tensions.shape[0]
    stage = np.empty(n)
    good_x = np.zeros(3)
    last_x = np.zeros(3)
    last = -1.0                  # the stage solved before ``done`` (none yet)
    good_jac = np.empty(9)
    for j in range(n):
        stage[j] = 0.25 * tensions[j]
    _cold_jacobian(stage, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, good_jac)
    done = 0.0
    step = 0.25
    it = 0
    status = NOT_CONVERGED
    while done < 1.0 and step >= CONTINUATION_MIN_STEP:
        target = min(1.0, done + step)
        for j in range(n):
            stage[j] = tensions[j] * target
        slope = (target - done) / (done - last) if last >= 0.0 else 0.0
        for c in range(3):
            x[c] = good_x[c] + slope * (good_x[c] - last_x[c])
        for c in range(9):
            jac[c] = good_jac[c]
        status, used = _newton(stage, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c,
                               ae_c, tol, max_iter, x, jac, curve, scratch, f, work)
        it += used
        if status == OK:
            last = done
            done = target
            for c in range(3):
                last_x[c] = good_x[c]
                good_x[c] = x[c]
            for c in range(9):
                good_jac[c] = jac[c]
            step = min(2.0 * step, 0.25)
        else:
            step *= 0.5
    if done < 1.0:
        return (status if status != OK else NOT_CONVERGED), it
    return OK, it


@numba.njit(cache=True)
def shoot(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, tol,
          max_iter, guess, jac_guess, refine, curve, info):
    """
    Find m(0) with m(L) = 0 (``_newton``); ``info`` receives the I_* columns.

    ``guess`` NaN asks for a cold start from the straight arm (m(0) = 0) and ``jac_guess``
    NaN for the cantilever estimate. A warm start that fails is retried cold; a cold start
    that fails is retried by continuation in the tensions (``_continuation``). With
    ``refine``, a solve that began from the estimate stores a finite-difference
    d m(L)/d m(0) (3 integrations), so that a warm start from it takes one step less.
    """
    x = np.empty(3)
    f = np.empty(3)
    jac = np.empty(9)
    scratch = np.empty(curve.shape)
    work = np.empty((6, S_T + cth.shape[0]))
    cold = math.isnan(guess[0])
    if cold:
        x[:] = 0.0
    else:
        x[:] = guess
    estimated = math.isnan(jac_guess[0])     # jac starts from the cantilever estimate
    if estimated:
        _cold_jacobian(tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, jac)
    else:
        jac[:] = jac_guess
    # A start from the straight arm that has not converged in COLD_ITERATIONS is far from
    # the shape (a soft arm that curls): the continuation below is quicker than going on.
    first = max_iter if not cold else min(max_iter, COLD_ITERATIONS)
    status, it = _newton(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c,
                         ae_c, tol, first, x, jac, curve, scratch, f, work)
    if status != OK and not cold:
        # A warm start too far away: start again from the straight arm.
        x[:] = 0.0
        _cold_jacobian(tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, jac)
        status, used = _newton(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c,
                               ae_c, tol, min(max_iter, COLD_ITERATIONS), x, jac, curve,
                               scratch, f, work)
        it += used
        estimated = True
    if status != OK:
        estimated = True
        status, used = _continuation(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth,
                                     sth, ei_c, ae_c, tol, max_iter, x, jac, curve, scratch,
                                     f, work)
        it += used
    if status == OK and estimated and refine and it > 1:
        # The secant matrix of a start from the estimate is poor warm-start data (a warm
        # start from it takes 3 steps, from the true d m(L)/d m(0) one): rebuild it at x.
        # (A solve done at its start, e.g. the straight arm, keeps the estimate.)
        if _fd_jacobian(x, f, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, dirs,
                        ei_c, ae_c, scratch, jac, work):
            it += 3
    info[I_STATUS] = status
    info[I_ITER] = it
    info[I_RESIDUAL] = _norm_inf(f)
    for c in range(3):
        info[I_M0 + c] = x[c]
    for c in range(9):
        info[I_JAC + c] = jac[c]
    finish(curve, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, info)


@numba.njit(cache=True)
def finish(curve, tensions, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, info):
    """
    Complete a solved curve (or NaN it if the solve failed).

    Orthonormalises R (Gram-Schmidt from the tangent, as the planar kernel normalises
    (cos, sin)), adds the quaternion, N, lambda and the backbone moment in the section frame,
    the tracker sensor position, and flags the laws' drives outside their ranges.
    """
    nt = cth.shape[0]
    ns = S_T + nt
    if info[I_STATUS] != OK:
        curve[:, :] = np.nan
        info[I_OUT_OF_RANGE] = 0.0
        for c in range(3):
            info[I_SENSOR + c] = np.nan
        return
    nodes = X.shape[0]
    out = 0.0
    slack = 1e-9
    for i in range(nodes):
        row = curve[i]
        a = np.array([row[S_R], row[S_R + 3], row[S_R + 6]])
        b = np.array([row[S_R + 1], row[S_R + 4], row[S_R + 7]])
        a /= math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        b -= (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * a
        b /= math.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2)
        c = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])
        for r in range(3):
            row[S_R + 3 * r] = a[r]
            row[S_R + 3 * r + 1] = b[r]
            row[S_R + 3 * r + 2] = c[r]
        # Quaternion (w, x, y, z) of R, Shepperd's branch choice.
        r00, r11, r22 = a[0], b[1], c[2]
        trace = r00 + r11 + r22
        if trace > 0.0:
            q = 2.0 * math.sqrt(1.0 + trace)
            qw, qx, qy, qz = 0.25 * q, (b[2] - c[1]) / q, (c[0] - a[2]) / q, \
                (a[1] - b[0]) / q
        elif r00 > r11 and r00 > r22:
            q = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
            qw, qx, qy, qz = (b[2] - c[1]) / q, 0.25 * q, (b[0] + a[1]) / q, \
                (c[0] + a[2]) / q
        elif r11 > r22:
            q = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
            qw, qx, qy, qz = (c[0] - a[2]) / q, (b[0] + a[1]) / q, 0.25 * q, \
                (c[1] + b[2]) / q
        else:
            q = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
            qw, qx, qy, qz = (a[1] - b[0]) / q, (c[0] + a[2]) / q, (c[1] + b[2]) / q, \
                0.25 * q
        if qw < 0.0:
            qw, qx, qy, qz = -qw, -qx, -qy, -qz
        row[ns + E_QW] = qw
        row[ns + E_QX] = qx
        row[ns + E_QY] = qy
        row[ns + E_QZ] = qz
        # Loads at the node, proximal side of an anchor (the tendon still attached).
        step = max(i - 1, 0)
        j = 2 * i
        total, my, mz, drive, _, _ = _loads(j, step, row, d, act, cth, sth)
        n = w[j] * (kc[C_GX] * a[0] + kc[C_GY] * a[1] + kc[C_GZ] * a[2]) - total
        row[ns + E_N] = n
        row[ns + E_LAM] = math.sqrt(1.0 + 2.0 * n / (fae[j] * _horner(ae_c, total)))
        m0, m1, m2 = row[S_M], row[S_M + 1], row[S_M + 2]
        row[ns + E_MB] = a[0] * m0 + a[1] * m1 + a[2] * m2
        row[ns + E_MB + 1] = b[0] * m0 + b[1] * m1 + b[2] * m2 - my
        row[ns + E_MB + 2] = c[0] * m0 + c[1] * m1 + c[2] * m2 - mz
        if (drive < kc[C_EI_LO] - slack or drive > kc[C_EI_HI] + slack or
                total < kc[C_AE_LO] - slack or total > kc[C_AE_HI] + slack):
            out = 1.0
    tip = curve[nodes - 1]
    info[I_OUT_OF_RANGE] = out
    for r in range(3):
        info[I_SENSOR + r] = tip[S_P + r] + kc[C_SENSOR] * tip[S_R + 3 * r]


@numba.njit(cache=True, parallel=True)
def shoot_batch(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, tol,
                max_iter, guess, jac_guess, order, chunks, curves, info):
    """
    Run ``shoot`` for every sample in ``order``, split into ``chunks`` parallel runs.

    A sample without its own warm start (NaN guess) continues from the previous converged
    sample of its run: ``order`` puts neighbours next to each other.
    """
    n = tensions.shape[0]
    nt = tensions.shape[1]
    for ch in numba.prange(chunks):
        start = ch * n // chunks
        stop = (ch + 1) * n // chunks
        # Predictor along the run: x(T) ~ x_prev + B (T - T_prev), with B = dx/dT learnt
        # by rank-one (Broyden) updates from consecutive converged samples.
        prev_x = np.full(3, np.nan)
        prev_j = np.full(9, np.nan)
        prev_t = np.zeros(nt)
        slope = np.zeros((3, nt))
        g = np.empty(3)
        for jj in range(start, stop):
            i = order[jj]
            jg = jac_guess[i]
            if math.isnan(guess[i, 0]):
                for r in range(3):
                    acc = prev_x[r]
                    for k in range(nt):
                        acc += slope[r, k] * (tensions[i, k] - prev_t[k])
                    g[r] = acc
                jg = prev_j
            else:
                g[:] = guess[i]
            shoot(tensions[i], dirs[i], X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c,
                  tol, max_iter, g, jg, True, curves[i], info[i])
            if info[i, I_STATUS] == OK:
                if not math.isnan(prev_x[0]):
                    dt2 = 0.0
                    for k in range(nt):
                        dt2 += (tensions[i, k] - prev_t[k]) ** 2
                    if dt2 > 0.0:
                        for r in range(3):
                            pred = 0.0
                            for k in range(nt):
                                pred += slope[r, k] * (tensions[i, k] - prev_t[k])
                            corr = (info[i, I_M0 + r] - prev_x[r] - pred) / dt2
                            for k in range(nt):
                                slope[r, k] += corr * (tensions[i, k] - prev_t[k])
                for r in range(3):
                    prev_x[r] = info[i, I_M0 + r]
                for c in range(9):
                    prev_j[c] = info[i, I_JAC + c]
                for k in range(nt):
                    prev_t[k] = tensions[i, k]
            else:
                prev_x[:] = np.nan
                prev_j[:] = np.nan
                slope[:, :] = 0.0
