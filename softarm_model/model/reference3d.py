"""
Reference solve of the 3-D rod with scipy: adaptive DOP853 and MINPACK's hybrid root.

The same equations as ``_kernel3d`` (docs/model3d.md), written independently from the
continuous params (no precomputed grid): the distal weight is integrated as a state, each
tendon segment between anchors is its own integration, and the base moment m(0) is found by
``scipy.optimize.root``. Slow; used by the tests and the benchmark as the yardstick.
"""
import math

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.optimize import root


def _sections(params):
    """Return (EI(s, drive), AE(s, axial), GJ(s, drive), mass per length(s)) callables."""
    body = params.body
    if body is None:
        rho0 = params.mass / params.length
        return (lambda s, dr: params.ei_scale * params.ei(dr),
                lambda s, ax: params.ae(ax),
                lambda s, dr: params.gj_ratio * params.ei(dr),
                lambda s: rho0)

    def section(s):
        return [float(v[0]) for v in body.section(np.array([s]))]

    return (lambda s, dr: params.ei_scale * section(s)[0], lambda s, ax: section(s)[1],
            lambda s, dr: section(s)[2], lambda s: section(s)[3])


def solve_reference(params, tensions, directions=None, rtol=1e-11, atol=1e-13, X=None):
    """
    Return (X, positions (nodes, 3), tip rotation (3, 3), success) for one tension sample.

    ``X`` (default: 201 even nodes) are the arc lengths at which positions are reported.
    """
    tendons = params.arm_tendons
    nt = len(tendons)
    t0 = np.maximum(np.asarray(tensions, dtype=float) - params.tension_bias, 0.0)
    dirs = np.ones(nt) if directions is None else np.asarray(directions, dtype=float)
    length = params.length
    g = np.array(params.gravity_vector3)
    ei, ae, gj, rho = _sections(params)
    total = quad(rho, 0.0, length, epsabs=1e-14, epsrel=1e-13,
                 points=params.body.stations[1:-1] if params.body is not None and
                 len(params.body.stations) > 2 else None, limit=200)[0]
    total += params.payload_mass
    e_r = [np.array([0.0, math.cos(t.angle), math.sin(t.angle)]) for t in tendons]
    anchors = np.array([t.anchor for t in tendons])
    if X is None:
        X = np.linspace(0.0, length, 201)

    def rhs(s, z, active):
        R, m, mass = z[3:12].reshape(3, 3), z[12:15], z[15]
        T = z[16:16 + nt]
        G = (total - mass) * g
        t = R[:, 0]
        moment = np.zeros(3)
        offsets = []
        for k in active:
            d = tendons[k].offset_at(s)
            offsets.append(d)
            moment += T[k] * d * np.cross(e_r[k], [1.0, 0.0, 0.0])
        axial = sum(T[k] for k in active)
        drive = np.linalg.norm(moment) / np.mean(offsets) if active else 0.0
        n = G @ t - axial
        lam = math.sqrt(1.0 + 2.0 * n / ae(s, axial))
        mb = R.T @ m - moment
        u = mb / (np.array([gj(s, drive), ei(s, drive), ei(s, drive)]) * lam)
        uhat = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        dp = lam * t
        dT = np.zeros(nt)
        for k in active:
            dT[k] = -dirs[k] * params.mu * T[k] * math.hypot(u[1], u[2])
        return np.concatenate([dp, (R @ uhat).ravel(), -np.cross(dp, G), [rho(s)], dT])

    cuts = sorted({0.0, length, *[a for a in anchors if a < length]})

    def shoot(m0, dense=False):
        z = np.concatenate([np.zeros(3), np.eye(3).ravel(), m0, [0.0], t0])
        pieces = []
        for a, b in zip(cuts, cuts[1:]):
            active = [k for k in range(nt) if anchors[k] >= b - 1e-12 * length]
            sol = solve_ivp(rhs, (a, b), z, method='DOP853', rtol=rtol, atol=atol,
                            args=(active,), dense_output=dense)
            if not sol.success:
                raise FloatingPointError(sol.message)
            pieces.append((a, b, sol))
            z = sol.y[:, -1]
        return z, pieces

    def residual(m0):
        try:
            return shoot(m0)[0][12:15]
        except (FloatingPointError, ValueError):
            return np.full(3, 1e3)

    found = root(residual, np.zeros(3), method='hybr', options={'xtol': 1e-14})
    z_tip, pieces = shoot(found.x, dense=True)
    positions = np.empty((X.size, 3))
    for i, s in enumerate(X):
        for a, b, sol in pieces:
            if a - 1e-15 <= s <= b + 1e-15:
                positions[i] = sol.sol(s)[:3]
                break
    success = bool(np.max(np.abs(z_tip[12:15])) < 1e-8)       # tip moment [N m]
    return X, positions, z_tip[3:12].reshape(3, 3), success
