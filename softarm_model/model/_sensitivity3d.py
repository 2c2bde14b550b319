"""
Tangent-linear (forward sensitivity) twin of the spatial kernel in ``_kernel3d.py``.

Along with the state z(X) (p, R, m, T) it integrates D(X) = dz/dq for q = (T_1(0), ...,
T_n(0), m(0)) by the same RK4 steps, so D is the exact derivative of the discrete solution.
The tensions and m(0) enter only as initial states, so D(0) is the identity on (S_T, S_M).
The base unknowns are eliminated by the implicit-function theorem on the tip residual
F = m(L):  dm(0)/dT = -F_m0^-1 F_T (docs/model3d.md, docs/control.md).
"""
import math

import numba
import numpy as np

from softarm_model.model._kernel3d import (_axial, _curvature, _loads, _rates, C_EIS, C_MU,
                                           FAST, I_M0, I_STATUS, OK, S_M, S_P, S_R, S_T,
                                           shoot)
from softarm_model.model._sensitivity import _horner_d


@numba.njit(cache=True, fastmath=FAST)
def _rhs_tangent(j, i, z, D, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c, ae_c, out,
                 dout, tmp):
    """Write dz/dX into ``out`` and (d rhs / dz) D into ``dout``; -1 where non-physical."""
    nt = cth.shape[0]
    nq = D.shape[1]
    total, my, mz, drive, mag, dbar = _loads(j, i, z, d, act, cth, sth)
    gx, gy, gz, n = _axial(j, z, w, kc, total)
    t0 = z[S_R]
    t1 = z[S_R + 3]
    t2 = z[S_R + 6]
    aeh, daeh = _horner_d(ae_c, total)
    ae = fae[j] * aeh
    law, dlaw = _horner_d(ei_c, drive)
    ei = kc[C_EIS] * fei[j] * law
    gj = fgj[j] * law
    if ae <= 0.0 or ei <= 0.0 or gj <= 0.0:
        return -1.0
    lam2 = 1.0 + 2.0 * n / ae
    if lam2 <= 0.0:
        return -1.0
    lam = math.sqrt(lam2)
    m0 = z[S_M]
    m1 = z[S_M + 1]
    m2 = z[S_M + 2]
    u0, u1, u2 = _curvature(z, my, mz, ei, gj, lam)
    bend = _rates(i, z, lam, u0, u1, u2, gx, gy, gz, kc, act, dirs, out)
    # Tangent: one column q at a time.
    for q in range(nq):
        dtotal = 0.0
        dmy = 0.0
        dmz = 0.0
        for k in range(nt):
            if act[k, i] > 0.0:
                dtk = D[S_T + k, q]
                dtotal += dtk
                dmy += dtk * d[k, j] * sth[k]
                dmz -= dtk * d[k, j] * cth[k]
        ddrive = 0.0
        if mag > 0.0:            # (no tendon attached: mag = 0)
            ddrive = (my * dmy + mz * dmz) / (mag * dbar)
        dt0 = D[S_R, q]
        dt1 = D[S_R + 3, q]
        dt2 = D[S_R + 6, q]
        dn = gx * dt0 + gy * dt1 + gz * dt2 - dtotal
        dae = fae[j] * daeh * dtotal
        dlw = dlaw * ddrive                   # d law; ei and gj scale with it
        rel = dlw / law
        dlam = (dn - n * dae / ae) / (ae * lam)
        rl = dlam / lam
        dm0 = D[S_M, q]
        dm1 = D[S_M + 1, q]
        dm2 = D[S_M + 2, q]
        db0 = (D[S_R, q] * m0 + D[S_R + 3, q] * m1 + D[S_R + 6, q] * m2 +
               z[S_R] * dm0 + z[S_R + 3] * dm1 + z[S_R + 6] * dm2)
        db1 = (D[S_R + 1, q] * m0 + D[S_R + 4, q] * m1 + D[S_R + 7, q] * m2 +
               z[S_R + 1] * dm0 + z[S_R + 4] * dm1 + z[S_R + 7] * dm2 - dmy)
        db2 = (D[S_R + 2, q] * m0 + D[S_R + 5, q] * m1 + D[S_R + 8, q] * m2 +
               z[S_R + 2] * dm0 + z[S_R + 5] * dm1 + z[S_R + 8] * dm2 - dmz)
        du0 = db0 / (gj * lam) - u0 * (rel + rl)
        du1 = db1 / (ei * lam) - u1 * (rel + rl)
        du2 = db2 / (ei * lam) - u2 * (rel + rl)
        dpx = dlam * t0 + lam * dt0
        dpy = dlam * t1 + lam * dt1
        dpz = dlam * t2 + lam * dt2
        dout[S_P, q] = dpx
        dout[S_P + 1, q] = dpy
        dout[S_P + 2, q] = dpz
        for a in range(3):
            r0 = z[S_R + 3 * a]
            r1 = z[S_R + 3 * a + 1]
            r2 = z[S_R + 3 * a + 2]
            e0 = D[S_R + 3 * a, q]
            e1 = D[S_R + 3 * a + 1, q]
            e2 = D[S_R + 3 * a + 2, q]
            dout[S_R + 3 * a, q] = e1 * u2 + r1 * du2 - e2 * u1 - r2 * du1
            dout[S_R + 3 * a + 1, q] = e2 * u0 + r2 * du0 - e0 * u2 - r0 * du2
            dout[S_R + 3 * a + 2, q] = e0 * u1 + r0 * du1 - e1 * u0 - r1 * du0
        dout[S_M, q] = -(dpy * gz - dpz * gy)
        dout[S_M + 1, q] = -(dpz * gx - dpx * gz)
        dout[S_M + 2, q] = -(dpx * gy - dpy * gx)
        dbend = 0.0
        if bend > 0.0:
            dbend = (u1 * du1 + u2 * du2) / bend
        for k in range(nt):
            dout[S_T + k, q] = -dirs[k] * kc[C_MU] * act[k, i] * (
                D[S_T + k, q] * bend + z[S_T + k] * dbend)
    return lam


@numba.njit(cache=True, fastmath=FAST)
def integrate_tangent(m_base, tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c,
                      ae_c, curve, dcurve):
    """
    Integrate state and tangent from the base with m(0) = ``m_base``; False if non-physical.

    ``curve`` (nodes, states) and ``dcurve`` (nodes, states, tendons + 3) receive the nodes.
    """
    nt = cth.shape[0]
    ns = S_T + nt
    nq = nt + 3
    z = np.zeros(ns)
    D = np.zeros((ns, nq))
    tmp = np.empty(ns)
    Dt = np.empty((ns, nq))
    ks = np.empty((4, ns))
    dks = np.empty((4, ns, nq))
    scratch = np.empty(ns)
    z[S_R] = 1.0
    z[S_R + 4] = 1.0
    z[S_R + 8] = 1.0
    for c in range(3):
        z[S_M + c] = m_base[c]
        D[S_M + c, nt + c] = 1.0
    for k in range(nt):
        z[S_T + k] = tensions[k]
        D[S_T + k, k] = 1.0
    nodes = X.shape[0]
    for i in range(nodes - 1):
        h = X[i + 1] - X[i]
        for c in range(ns):
            curve[i, c] = z[c]
            for q in range(nq):
                dcurve[i, c, q] = D[c, q]
        if _rhs_tangent(2 * i, i, z, D, kc, w, fae, fei, fgj, d, act, cth, sth, dirs, ei_c,
                        ae_c, ks[0], dks[0], scratch) < 0:
            return False
        for stage in range(3):          # RK4: half, half, full step; samples 2i+1, 2i+1, 2i+2
            a = (0.5, 0.5, 1.0)[stage] * h
            for c in range(ns):
                tmp[c] = z[c] + a * ks[stage, c]
                for q in range(nq):
                    Dt[c, q] = D[c, q] + a * dks[stage, c, q]
            if _rhs_tangent(2 * i + 1 + stage // 2, i, tmp, Dt, kc, w, fae, fei, fgj, d, act,
                            cth, sth, dirs, ei_c, ae_c, ks[stage + 1], dks[stage + 1],
                            scratch) < 0:
                return False
        for c in range(ns):
            z[c] += h / 6.0 * (ks[0, c] + 2.0 * ks[1, c] + 2.0 * ks[2, c] + ks[3, c])
            for q in range(nq):
                D[c, q] += h / 6.0 * (dks[0, c, q] + 2.0 * dks[1, c, q] + 2.0 * dks[2, c, q] +
                                      dks[3, c, q])
    for c in range(ns):
        curve[nodes - 1, c] = z[c]
        for q in range(nq):
            dcurve[nodes - 1, c, q] = D[c, q]
    return True


@numba.njit(cache=True)
def eliminate(dcurve, total, f_m0):
    """
    Total derivatives d z / d T (nodes, states, tendons) with m(0) following the tensions.

    The tip residual m(L) = 0 gives dm(0)/dT = -F_m0^-1 F_T; ``f_m0`` receives F_m0 (3 x 3).
    False if F_m0 is singular.
    """
    nodes, ns, nq = dcurve.shape
    nt = nq - 3
    last = nodes - 1
    for r in range(3):
        for c in range(3):
            f_m0[r, c] = dcurve[last, S_M + r, nt + c]
    if not abs(np.linalg.det(f_m0)) > 1e-300:
        return False
    rhs = np.empty((3, nt))
    for r in range(3):
        for k in range(nt):
            rhs[r, k] = -dcurve[last, S_M + r, k]
    dm0 = np.linalg.solve(f_m0, rhs)
    for i in range(nodes):
        for c in range(ns):
            for k in range(nt):
                acc = dcurve[i, c, k]
                for r in range(3):
                    acc += dcurve[i, c, nt + r] * dm0[r, k]
                total[i, c, k] = acc
    return True


@numba.njit(cache=True)
def outputs(curve, total, idx, offsets, pos, dpos, omega, frames):
    """
    Write points, derivatives, frames and rotation rates at nodes ``idx``.

    Points have section-frame ``offsets``, derivatives are along ``total``; the frames are
    orthonormalised as ``_kernel3d.finish`` does (Gram-Schmidt from the tangent), omega is
    the rotation rate (dR = [omega]x R); all differentiated exactly.
    """
    nt = total.shape[2]
    R = np.empty((3, 3))
    dR = np.empty((3, 3))
    for kk in range(idx.shape[0]):
        i = idx[kk]
        c0 = np.array([curve[i, S_R], curve[i, S_R + 3], curve[i, S_R + 6]])
        c1 = np.array([curve[i, S_R + 1], curve[i, S_R + 4], curve[i, S_R + 7]])
        n0 = math.sqrt(c0[0] ** 2 + c0[1] ** 2 + c0[2] ** 2)
        a = c0 / n0
        ab = a[0] * c1[0] + a[1] * c1[1] + a[2] * c1[2]
        bp = c1 - ab * a
        nb = math.sqrt(bp[0] ** 2 + bp[1] ** 2 + bp[2] ** 2)
        b = bp / nb
        c = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])
        for r in range(3):
            R[r, 0] = a[r]
            R[r, 1] = b[r]
            R[r, 2] = c[r]
        for r in range(3):
            frames[kk, r, :] = R[r, :]
            acc = curve[i, S_P + r]
            for s in range(3):
                acc += R[r, s] * offsets[kk, s]
            pos[kk, r] = acc
        for q in range(nt):
            d0 = np.array([total[i, S_R, q], total[i, S_R + 3, q], total[i, S_R + 6, q]])
            d1 = np.array([total[i, S_R + 1, q], total[i, S_R + 4, q], total[i, S_R + 7, q]])
            da = (d0 - a * (a[0] * d0[0] + a[1] * d0[1] + a[2] * d0[2])) / n0
            dab = (da[0] * c1[0] + da[1] * c1[1] + da[2] * c1[2] +
                   a[0] * d1[0] + a[1] * d1[1] + a[2] * d1[2])
            dbp = d1 - dab * a - ab * da
            db = (dbp - b * (b[0] * dbp[0] + b[1] * dbp[1] + b[2] * dbp[2])) / nb
            dc = np.array([da[1] * b[2] - da[2] * b[1] + a[1] * db[2] - a[2] * db[1],
                           da[2] * b[0] - da[0] * b[2] + a[2] * db[0] - a[0] * db[2],
                           da[0] * b[1] - da[1] * b[0] + a[0] * db[1] - a[1] * db[0]])
            for r in range(3):
                dR[r, 0] = da[r]
                dR[r, 1] = db[r]
                dR[r, 2] = dc[r]
            for r in range(3):
                acc = total[i, S_P + r, q]
                for s in range(3):
                    acc += dR[r, s] * offsets[kk, s]
                dpos[kk, r, q] = acc
            # omega: the axial vector of dR R^T.
            w = dR @ R.T
            omega[kk, 0, q] = 0.5 * (w[2, 1] - w[1, 2])
            omega[kk, 1, q] = 0.5 * (w[0, 2] - w[2, 0])
            omega[kk, 2, q] = 0.5 * (w[1, 0] - w[0, 1])


@numba.njit(cache=True)
def pose_tangent(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, tol,
                 max_iter, guess, slope, factor, curve, info, tcurve, dcurve, total, f_m0,
                 idx, offsets, pos, dpos, omega, frames, pose, jac):
    """
    Solve (``_kernel3d.shoot``) and differentiate the tip in one call; False if it fails.

    ``pose`` receives the tip position and unit tangent, ``jac`` their derivatives by the
    measured tensions (``factor``: d arm / d measured per tendon); ``f_m0`` the exact
    d m(L)/d m(0) for the next warm start. ``idx`` is the tip node, ``offsets`` zeros (1, 3).
    """
    shoot(tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth, ei_c, ae_c, tol,
          max_iter, guess, slope, False, curve, info)
    if info[I_STATUS] != OK:
        return False
    m0 = info[I_M0:I_M0 + 3].copy()
    if not integrate_tangent(m0, tensions, dirs, X, kc, w, fae, fei, fgj, d, act, cth, sth,
                             ei_c, ae_c, tcurve, dcurve):
        return False
    if not eliminate(dcurve, total, f_m0):
        return False
    nt = cth.shape[0]
    for k in range(nt):
        if factor[k] != 1.0:
            total[:, :, k] *= factor[k]
    outputs(tcurve, total, idx, offsets, pos, dpos, omega, frames)
    for r in range(3):
        pose[r] = pos[0, r]
        pose[3 + r] = frames[0, r, 0]
    t0 = frames[0, 0, 0]
    t1 = frames[0, 1, 0]
    t2 = frames[0, 2, 0]
    for k in range(nt):
        for r in range(3):
            jac[r, k] = dpos[0, r, k]
        w0 = omega[0, 0, k]
        w1 = omega[0, 1, k]
        w2 = omega[0, 2, k]
        jac[3, k] = w1 * t2 - w2 * t1           # omega x t
        jac[4, k] = w2 * t0 - w0 * t2
        jac[5, k] = w0 * t1 - w1 * t0
    return True
