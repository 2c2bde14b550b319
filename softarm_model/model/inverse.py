"""
Inverse statics: the base tensions that put the tip (or the tip and its angle) at a target.

Projected Gauss-Newton on the tensions inside their bounds, with the exact Jacobian of
``jacobian.PoseModel``; where the tip leaves tensions free (a null space of the Jacobian),
a step along it lowers the total tension until a bound stops it. A target outside the
workspace ends at the closest reachable pose (NEAREST), a bound-constrained least-squares
point.
"""
import dataclasses
from dataclasses import dataclass
import enum
import math

import numpy as np

from softarm_model.model.jacobian import pose_model, tendon_count
from softarm_model.model.params import ArmParams

DEFAULT_MAX_TENSION = 20.0      # N, per tendon, when no law gives a calibrated range
STALL = 4                       # accepted iterations over which a stalled distance is judged
FAST_PASSES = 4                 # solves the warm fast path may take before the robust path
RANK_RTOL = 1e-9                # singular values below this share of the largest: null space
TARGET_ROWS = ('x', 'y', 'z', 'phi')
SEED_TABLES = 8                 # restart grids kept (params, bounds, directions)
SEED_GRID = 729                 # seeds of a 3-D grid at most (9 per tendon for 3 tendons)
_SEEDS = {}
ANGLE_ROWS = ('phi', 'tx', 'ty', 'tz')     # weighted by the length: an arc in m
FAR_TARGET = 20.0               # arm lengths: a target beyond is pulled in to this distance


class InverseStatus(enum.IntEnum):
    """Outcome of an inverse."""

    REACHED = 0     # the tip is at the target (within tolerance)
    NEAREST = 1     # outside the workspace: the closest reachable pose
    FAILED = 2      # no converged answer (the solves failed or the iteration stalled)


@dataclass(frozen=True)
class TensionBounds:
    """
    Per-tendon tension limits [N]: a minimum pretension and a maximum.

    Validated on construction; ``for_params`` builds one for a params set.
    """

    minimum: tuple
    maximum: tuple

    def __post_init__(self):
        lo = tuple(float(v) for v in np.atleast_1d(self.minimum))
        hi = tuple(float(v) for v in np.atleast_1d(self.maximum))
        if len(lo) == 1 and len(hi) > 1:
            lo = lo * len(hi)
        if len(hi) == 1 and len(lo) > 1:
            hi = hi * len(lo)
        if len(lo) != len(hi):
            raise ValueError(f'bounds: minimum has {len(lo)} tendons, maximum {len(hi)}')
        for i, (a, b) in enumerate(zip(lo, hi)):
            if not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError(f'bounds: tendon {i + 1} limits must be finite, got {a}, {b}')
            if a < 0 or b <= a:
                raise ValueError(f'bounds: tendon {i + 1} needs 0 <= minimum < maximum, got '
                                 f'{a}, {b}')
        object.__setattr__(self, 'minimum', lo)
        object.__setattr__(self, 'maximum', hi)

    @classmethod
    def for_params(cls, params, minimum=0.0, maximum=None):
        """
        Return bounds for every tendon of ``params``.

        ``maximum`` defaults to the upper end of the AE law's calibrated range (it is fitted on
        the summed tension, so no tendon alone should exceed it), else DEFAULT_MAX_TENSION.
        """
        n = tendon_count(params)
        if maximum is None:
            hi = params.ae.calibrated_range[1]
            maximum = hi if math.isfinite(hi) else DEFAULT_MAX_TENSION
        lo = np.broadcast_to(np.asarray(minimum, dtype=float), (n,))
        hi = np.broadcast_to(np.asarray(maximum, dtype=float), (n,))
        return cls(tuple(lo), tuple(hi))

    @property
    def lower(self):
        """Minimum tensions as an array."""
        return np.array(self.minimum)

    @property
    def upper(self):
        """Maximum tensions as an array."""
        return np.array(self.maximum)

    def __len__(self):
        """Return the number of tendons."""
        return len(self.minimum)


@dataclass(frozen=True)
class InverseResult:
    """
    The answer of ``inverse``: tensions, the pose they give, and how close it is.

    ``pose`` holds the model's rows (``rows``: x, y, phi planar); ``distance`` is the tip's
    distance to the target position [m], ``angle_error`` the tip angle error [rad] (NaN
    without an angle target). ``m0`` and ``slope`` are warm-start data for the next call.
    """

    status: InverseStatus
    tensions: np.ndarray
    rows: tuple
    pose: np.ndarray
    target: dict
    distance: float
    angle_error: float
    jacobian: np.ndarray
    iterations: int
    message: str
    m0: float = math.nan
    slope: np.ndarray = None      # 3-D: d m(L)/d m(0) at m0 (warm-start data)

    @property
    def ok(self):
        """Return True unless the inverse FAILED."""
        return self.status != InverseStatus.FAILED

    @property
    def tip(self):
        """Return the reached tip as {row: value}."""
        return dict(zip(self.rows, (float(v) for v in self.pose)))


def _target(params, target, phi, direction=None):
    values = np.asarray(target, dtype=float).ravel()
    if params.spatial:
        if values.size != 3:
            raise ValueError(f'a 3-D arm takes a target (x, y, z) [m], got {values.size} values')
        if phi is not None:
            raise ValueError('phi is the planar tip angle; a 3-D arm takes direction=(tx, ty, '
                             'tz)')
    elif values.size not in (2, 3):
        raise ValueError(f'target must be (x, y) or (x, y, z) [m], got {values.size} values')
    elif direction is not None:
        raise ValueError('direction is for a 3-D arm; the planar arm takes phi')
    named = dict(zip(TARGET_ROWS, values))
    if phi is not None:
        named['phi'] = float(phi)
    if direction is not None:
        axis = np.asarray(direction, dtype=float).ravel()
        norm = float(np.linalg.norm(axis)) if axis.size == 3 else math.nan
        if not (math.isfinite(norm) and norm > 0.0):
            raise ValueError('direction must be a finite non-zero (tx, ty, tz)')
        named.update(zip(('tx', 'ty', 'tz'), (float(v) for v in axis / norm)))
    for name, value in named.items():
        if not math.isfinite(value):
            raise ValueError(f'target {name} must be finite, got {value}')
    return named


def _pulled_in(named, length):
    """
    Return the target moved radially onto the sphere of ``FAR_TARGET`` lengths, or None.

    A target that far is outside the workspace whatever its distance: the tensions nearest
    it are those nearest its point on that sphere, which the solver meets with sane numbers.
    """
    position = np.array([named.get(k, 0.0) for k in TARGET_ROWS[:3]])
    distance = math.hypot(*position)            # scaled: no overflow up to 1.8e308 m
    radius = FAR_TARGET * length
    if distance <= radius * 1.001:
        return None
    return position * (radius / distance)


def _seen_from(answer, named):
    """Re-judge an answer reached for a pulled-in target against the real ``named`` one."""
    pose = answer.tip
    distance = math.hypot(*(pose.get(k, 0.0) - named.get(k, 0.0) for k in TARGET_ROWS[:3]))
    status = answer.status if answer.status == InverseStatus.FAILED else \
        InverseStatus.NEAREST
    return dataclasses.replace(answer, status=status, target=named, distance=distance,
                               message=f'target outside the workspace: nearest tensions, '
                                       f'tip {distance:.3g} m from it')


def _bounds(params, bounds, n):
    if bounds is None:
        bounds = TensionBounds.for_params(params)
    if not isinstance(bounds, TensionBounds):
        raise ValueError('bounds must be a TensionBounds')
    if len(bounds) != n:
        raise ValueError(f'bounds list {len(bounds)} tendons, the arm has {n}')
    return bounds


class _Problem:
    """Weighted residual rows of the target; an angle counts as its arc over L, in m."""

    def __init__(self, model, named, length):
        self.model = model
        self.names = tuple(named)
        self.target = np.array([named[k] for k in self.names])
        self.weights = np.array([length if k in ANGLE_ROWS else 1.0 for k in self.names])
        rows = model.rows
        self.index = [rows.index(k) if k in rows else -1 for k in self.names]
        self.position = np.array([k not in ANGLE_ROWS for k in self.names])

    def __call__(self, tensions):
        ok, pose, jac = self.model(tensions)
        if not ok:
            return ok, pose, jac, None, None
        return (ok, pose, jac, *self.residual(pose, jac))

    def residual(self, pose, jac):
        """Return the weighted residual rows and their Jacobian at a model pose."""
        values = np.array([pose[i] if i >= 0 else 0.0 for i in self.index])
        grads = np.array([jac[i] if i >= 0 else np.zeros(jac.shape[1]) for i in self.index])
        return self.weights * (values - self.target), self.weights[:, None] * grads

    def errors(self, r):
        pos = float(np.linalg.norm(r[self.position]))
        ang = r[~self.position] / self.weights[~self.position]
        if ang.size == 3:       # a 3-D direction: the angle between the unit vectors
            return pos, 2.0 * math.asin(min(1.0, 0.5 * float(np.linalg.norm(ang))))
        return pos, (float(abs(ang[0])) if ang.size else math.nan)


def _free_step(J, r, free, damping=0.0):
    """
    Least-norm Gauss-Newton step on the free tensions, and their null-space basis.

    ``damping`` (a share of the largest singular value) regularises it Levenberg-Marquardt
    style, s / (s^2 + mu^2), so a fold of the map (a singular Jacobian) gives no huge step.
    """
    n = J.shape[1]
    step = np.zeros(n)
    idx = np.flatnonzero(free)
    if idx.size == 0:
        return step, np.zeros((n, 0))
    u, s, vt = np.linalg.svd(J[:, idx])
    rank = int(np.count_nonzero(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    if rank:
        mu2 = (damping * s[0]) ** 2
        gain = s[:rank] / (s[:rank] ** 2 + mu2)
        step[idx] = -vt[:rank].T @ ((u[:, :rank].T @ r) * gain)
    null = np.zeros((n, idx.size - rank))
    null[idx] = vt[rank:].T
    return step, null


def _limit(T, d, lo, hi):
    """Largest a in (0, 1] keeping T + a d inside [lo, hi]."""
    a = 1.0
    with np.errstate(divide='ignore', invalid='ignore'):
        a = min(a, np.min(np.where(d < 0, (lo - T) / d, np.inf)),
                np.min(np.where(d > 0, (hi - T) / d, np.inf)))
    return max(a, 0.0)


def inverse(params, target, *, phi=None, direction=None, initial=None, bounds=None,
            directions=None, tolerance=1e-9, max_iterations=100, restarts=True):
    """
    Return the InverseResult of the tensions that put the tip at ``target``.

    ``target`` is (x, y) or (x, y, z) [m] in softarm_base; ``phi`` [rad], if given, asks for
    the tip angle too (3-D: ``direction`` (tx, ty, tz), the tip tangent). ``bounds`` is a
    TensionBounds (default: ``for_params``); ``initial`` a previous InverseResult (or
    tensions) to start from; ``directions`` the friction signs per
    tendon, eq. (1). Among tensions reaching the target, the least total tension is chosen.
    ``tolerance`` [m] is the REACHED distance (an angle counts as its arc over the length).
    A cold 3-D inverse starts from the grid tensions whose tip comes nearest (the grid's
    poses are solved once per params, bounds and directions, and kept), a planar one from the
    lower bounds. A target not reached from the start is retried from the grid tensions whose
    tips come nearest (the distance is not convex: the map folds); ``restarts=False`` skips
    that after a warm start that ends NEAREST (cheap, but it may stop at a local minimum).
    Raises ValueError for bad input; an unreachable target is a status, not an error.
    """
    if not isinstance(params, ArmParams):
        raise ValueError('params must be an ArmParams')
    named = _target(params, target, phi, direction)
    near = _pulled_in(named, params.length)
    if near is not None:
        given = sum(key in named for key in TARGET_ROWS[:3])        # (x, y) or (x, y, z)
        answer = inverse(params, near[:given], phi=phi, direction=direction, initial=initial,
                         bounds=bounds, directions=directions, tolerance=tolerance,
                         max_iterations=max_iterations, restarts=restarts)
        return _seen_from(answer, named)
    n = tendon_count(params)
    bounds = _bounds(params, bounds, n)
    if not (tolerance > 0 and math.isfinite(tolerance)):
        raise ValueError(f'tolerance must be a positive number of metres, got {tolerance}')
    lo, hi = bounds.lower, bounds.upper
    model = pose_model(params, directions)
    problem = _Problem(model, named, params.length)
    if isinstance(initial, InverseResult):
        start = np.asarray(initial.tensions, dtype=float)
        if initial.status != InverseStatus.FAILED and start.shape == (n,):
            fast = _fast_newton(problem, initial, lo, hi, tolerance)
            if fast.status == InverseStatus.REACHED:
                return fast
            _warm(model, initial)
    elif initial is not None:
        start = np.asarray(initial, dtype=float).ravel()
    elif params.spatial:
        start = next(_starts(problem, lo, hi, directions, nearest=1), lo)
    else:
        start = lo.copy()
    if start.shape != (n,) or not np.isfinite(start).all():
        raise ValueError(f'initial must give {n} finite tensions')
    answer = _iterate(problem, np.clip(start, lo, hi), lo, hi, tolerance, max_iterations)
    if params.spatial and answer.status == InverseStatus.NEAREST:
        answer = _release(problem, answer, lo, hi, tolerance, max_iterations)
    if answer.status == InverseStatus.REACHED or (
            initial is not None and answer.status == InverseStatus.NEAREST and not restarts):
        return answer
    # Outside, or a local minimum: the distance is not convex in the tensions (the map folds),
    # so also start from the grid tensions whose tips come closest; keep the closest.
    for corner in _starts(problem, lo, hi, directions):
        model.m0 = math.nan
        other = _iterate(problem, corner, lo, hi, tolerance, max_iterations)
        if other.status == InverseStatus.REACHED:
            return other
        if other.status == InverseStatus.NEAREST and (
                answer.status == InverseStatus.FAILED or other.distance < answer.distance -
                1e-12 or (other.distance <= answer.distance + 1e-12 and
                          other.tensions.sum() < answer.tensions.sum())):
            answer = other
    return answer


def _warm(model, initial):
    """Warm-start the model's shooting from a previous answer."""
    model.m0 = initial.m0
    if initial.slope is not None and hasattr(model, 'slope'):
        model.slope = np.array(initial.slope, dtype=float)


def _fast_newton(problem, initial, lo, hi, tol, passes=FAST_PASSES):
    """
    Plain Newton from a previous answer, its analytic Jacobian making the first step.

    REACHED when it lands on the target inside the bounds with the tensions locally unique
    (a full-rank Jacobian: no null space to lower the total along); otherwise an answer
    whose status is not REACHED, and ``inverse`` takes the robust path.
    """
    model = problem.model
    _warm(model, initial)
    T = np.array(initial.tensions, dtype=float)
    r, Jr = problem.residual(initial.pose, initial.jacobian)
    span = hi - lo
    cost = float(r @ r)
    for it in range(1, passes + 1):
        step = _newton_step(Jr, r)
        if step is None:
            break
        T_new = T + step
        outside = np.maximum(lo - T_new, T_new - hi)
        if (outside > 1e-9 * span).any():
            break       # the bounds bind: their active set is the robust path's job
        T = np.clip(T_new, lo, hi)
        ok, pose, jac, r, Jr = problem(T)
        if not ok:
            break
        new_cost = float(r @ r)
        if math.sqrt(new_cost) <= tol:
            sv = np.linalg.svd(Jr, compute_uv=False)
            if sv.size < T.size or not sv[-1] > RANK_RTOL * sv[0]:
                break       # redundant tensions: the least total is the robust path's job
            best = (T, pose, jac, r, new_cost, model.m0, Jr)
            return _answer(problem, InverseStatus.REACHED, T, best, it, 'reached')
        if not new_cost < cost:
            break
        cost = new_cost
    return _answer(problem, InverseStatus.FAILED, T, None, 0, 'fast path declined')


def _newton_step(Jr, r):
    """Gauss-Newton step -J^+ r of a full-rank J, or None (singular or not finite)."""
    try:
        if Jr.shape[0] == Jr.shape[1]:
            step = np.linalg.solve(Jr, -r)
        else:
            step = np.linalg.solve(Jr.T @ Jr, -(Jr.T @ r))
    except np.linalg.LinAlgError:
        return None
    return step if np.isfinite(step).all() else None


def _release(problem, answer, lo, hi, tol, max_iterations, share=0.1):
    """
    Retry a NEAREST that rests on bounds from the tensions there moved ``share`` inward.

    In 3-D the active set can pin a tendon at its bound on a branch that only nearly reaches
    the target, while the target lies just beside, on the other side of a fold.
    """
    span = hi - lo
    T = np.array(answer.tensions, dtype=float)
    at_lo, at_hi = T <= lo + 1e-9 * span, T >= hi - 1e-9 * span
    if not (at_lo | at_hi).any():
        return answer
    T[at_lo] += share * span[at_lo]
    T[at_hi] -= share * span[at_hi]
    problem.model.m0 = math.nan
    other = _iterate(problem, T, lo, hi, tol, max_iterations)
    if other.status == InverseStatus.REACHED or (
            other.status == InverseStatus.NEAREST and other.distance < answer.distance):
        return other
    return answer


def _starts(problem, lo, hi, directions, nearest=3):
    """Yield the grid tensions (corners included) whose poses come nearest the target."""
    grid, poses = _seed_table(problem.model, lo, hi, directions)
    values = np.where(np.array(problem.index) >= 0, poses[:, problem.index], 0.0)
    cost = np.sum((problem.weights * (values - problem.target)) ** 2, axis=1)
    cost[~np.isfinite(cost)] = np.inf
    for k in np.argsort(cost)[:nearest]:
        if np.isfinite(cost[k]):
            yield grid[k].copy()    # a start of its own: the kept table is never an answer


def _seed_table(model, lo, hi, directions):
    """
    Return the restart grid's tensions and model poses for these params, bounds, directions.

    The poses do not depend on the target, so they are solved once and kept (the last
    SEED_TABLES tables): a restart then costs no solve.
    """
    dirs = None if directions is None else tuple(np.ravel(directions).tolist())
    key = (model.params, dirs, lo.tobytes(), hi.tobytes())
    table = _SEEDS.pop(key, None)
    if table is None:
        n = lo.size
        per_tendon = 9 if n <= 2 else max(3, int(round(SEED_GRID ** (1.0 / n), 9)))
        axes = [np.linspace(a, b, per_tendon) for a, b in zip(lo, hi)]
        grid = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, n)
        poses = np.full((len(grid), len(model.rows)), np.nan)
        # One compiled call per grid point, each warm from the last (faster than a batch
        # solve this small, which pays for its thread pool).
        model.m0 = math.nan
        for k, tensions in enumerate(grid):
            ok, pose, _ = model(tensions)
            if ok:
                poses[k] = pose
        table = (grid, poses)
        while len(_SEEDS) >= SEED_TABLES:
            _SEEDS.pop(next(iter(_SEEDS)))
    _SEEDS[key] = table         # most recently used last
    model.m0 = math.nan
    return table


def _null_descent(Jr, r, T, free, at_lo, at_hi):
    """Direction lowering the total tension without moving the tip (first order), or 0."""
    free = free.copy()
    for _ in range(T.size):
        _, null = _free_step(Jr, r, free)
        if not null.shape[1]:
            break
        e = -null @ (null.T @ np.ones_like(T))
        blocked = free & ((at_lo & (e < 0)) | (at_hi & (e > 0)))
        if not blocked.any():
            return e if np.abs(e).max() > 1e-9 else np.zeros_like(T)
        free &= ~blocked
    return np.zeros_like(T)


def _secant_update(S, s, y):
    """
    Symmetric rank-one update of the residual-curvature term S = sum r_i Hess(r_i).

    Secant condition S s = y with y = (J_new - J_old)^T r_new (the NL2SOL choice): it gives
    Gauss-Newton the curvature it lacks where the residual is large, e.g. at a fold.
    """
    v = y - S @ s
    denom = float(v @ s)
    if abs(denom) > 1e-8 * float(np.linalg.norm(v) * np.linalg.norm(s)) and denom != 0.0:
        S = S + np.outer(v, v) / denom
    return S


def _structured_step(J, r, S, free, fallback):
    """Newton step on the free tensions with J^T J + S; ``fallback`` if not positive."""
    idx = np.flatnonzero(free)
    if idx.size == 0 or not S.any():
        return fallback
    Jf = J[:, idx]
    H = Jf.T @ Jf + S[np.ix_(idx, idx)]
    try:
        chol = np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return fallback
    g = Jf.T @ r
    step = np.zeros(J.shape[1])
    step[idx] = -np.linalg.solve(chol.T, np.linalg.solve(chol, g))
    return step


def _iterate(problem, T, lo, hi, tol, max_iterations):
    model = problem.model
    length = model.params.length
    span = hi - lo
    best = None             # (tensions, pose, jac, r, cost, m0, Jr) of the last accepted point
    step = None
    null_move = False
    costs = []
    curvature = np.zeros((T.size, T.size))     # secant model of sum r_i Hess(r_i)
    it = 0
    while it < max_iterations:
        it += 1
        ok, pose, jac, r, Jr = problem(T)
        cost = float(r @ r) if ok else math.inf
        if best is not None and not null_move and not cost <= best[4] * (1 + 1e-12) + 1e-30:
            # Backtrack toward the last accepted point (a failed solve or a worse fit).
            step = 0.5 * step
            if np.abs(step).max() <= 1e-13 * (1.0 + np.abs(best[0]).max()):
                break
            model.m0 = best[5]
            T = best[0] + step
            continue
        if not ok:
            if best is None:
                return _answer(problem, InverseStatus.FAILED, T, None, it,
                               'the solve fails at the start tensions')
            break
        costs.append(cost)
        if best is not None and not null_move:
            curvature = _secant_update(curvature, T - best[0], (Jr - best[6]).T @ r)
        best = (T, pose, jac, r, cost, model.m0, Jr)
        at_lo, at_hi = T <= lo + 1e-12 * span, T >= hi - 1e-12 * span
        # Damping shrinks with the residual: none at a zero-residual solution (quadratic).
        damping = min(0.1, math.sqrt(cost) / length)
        # Active set: a tension at a bound stays there while the Gauss-Newton step of the
        # tensions still free pushes it out of the box.
        free = np.ones(T.size, dtype=bool)
        large = math.sqrt(cost) > 10.0 * tol
        for _ in range(T.size + 1):
            d, null = _free_step(Jr, r, free, damping)
            if large:
                d = _structured_step(Jr, r, curvature, free, d)
            out = free & ((at_lo & (d < 0)) | (at_hi & (d > 0)))
            if not out.any():
                break
            free &= ~out
        null_move = False
        if math.sqrt(cost) <= tol:
            e = _null_descent(Jr, r, T, free, at_lo, at_hi) if null.shape[1] else None
            if e is None or not e.any():
                return _answer(problem, InverseStatus.REACHED, T, best, it, 'reached')
            # Redundant tensions: lower the total along the null space, to a bound at most.
            reach = span.max() / np.abs(e).max()
            d = e * reach * _limit(T, e * reach, lo, hi)
            null_move = True
        a = _limit(T, d, lo, hi)
        # A step that leaves the box is cut at the bound; one into a bound is projected.
        T_new = np.clip(T + d if a < 1e-6 else T + a * d, lo, hi)
        step = T_new - T
        # Stalled: the distance has not changed (a fold makes the cost flat, quartic).
        stalled = not null_move and len(costs) > STALL and \
            costs[-1 - STALL] - cost <= 1e-9 * cost
        if np.abs(step).max() <= 1e-12 * (1.0 + np.abs(T).max()) or stalled:
            return _settled(problem, best, it, tol, lo, hi, costs)
        T = T_new
    if best is None:
        return _answer(problem, InverseStatus.FAILED, T, None, it, 'no converged solve')
    return _settled(problem, best, it, tol, lo, hi, costs, exhausted=True)


def _settled(problem, best, it, tol, lo, hi, costs, exhausted=False):
    """Classify the last accepted point: REACHED, NEAREST (stationary) or FAILED."""
    T, _, _, r, cost, _, Jr = best
    dist = problem.errors(r)[0]
    if math.sqrt(cost) <= tol:
        return _answer(problem, InverseStatus.REACHED, T, best, it, 'reached')
    # Stationary for the bounded least squares: the projected gradient step is small.
    g = Jr.T @ r
    scale = float(np.linalg.norm(Jr, 2)) ** 2
    moved = np.clip(T - g / max(scale, 1e-300), lo, hi) - T
    flat = len(costs) > STALL and costs[-1 - STALL] - cost <= 1e-6 * cost
    if not exhausted or flat or np.abs(moved).max() <= 1e-6 * (1.0 + np.abs(T).max()):
        return _answer(problem, InverseStatus.NEAREST, T, best, it,
                       f'outside the workspace: nearest pose {dist:.3g} m away')
    return _answer(problem, InverseStatus.FAILED, T, best, it,
                   f'no convergence in {it} iterations ({dist:.3g} m from the target)')


def _answer(problem, status, T, best, iterations, message):
    model = problem.model
    if best is None:
        nan = np.full(len(model.rows), np.nan)
        return InverseResult(status, np.asarray(T, dtype=float), model.rows, nan,
                             dict(zip(problem.names, problem.target)), math.nan, math.nan,
                             np.full((len(model.rows), T.size), np.nan), iterations, message)
    T, pose, jac, r, _, m0, _ = best
    dist, angle = problem.errors(r)
    slope = getattr(model, 'slope', None)
    return InverseResult(status, np.array(T, dtype=float), model.rows, np.array(pose),
                         dict(zip(problem.names, (float(v) for v in problem.target))),
                         dist, angle, np.array(jac), iterations, message, m0,
                         None if slope is None else np.array(slope))
