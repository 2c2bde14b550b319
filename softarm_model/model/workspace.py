"""
The reachable tip set over the tension bounds, as a closed boundary polyline in the plane.

The tension box is swept along lines of constant bending drive d = T1 - T2, over the
summed tension S the bounds allow. On each line the candidates for the boundary are its two
ends (tendons at a bound) and its folds, where det(d tip / dT) changes sign (the strain
S / AE(S) of eq. (36) is not monotonic, so the map folds inside the box). The one farthest
from the base is on the outer boundary, the nearest on the inner one.

3-D arms (any tendon count): tips sampled on the faces of the tension box (workspace3d).
"""
from dataclasses import dataclass

import numpy as np

from softarm_model.model.inverse import TensionBounds
from softarm_model.model.jacobian import N_TENDONS, PoseModel, tendon_count
from softarm_model.model.params import ArmParams
from softarm_model.model.solver import solve


@dataclass(frozen=True)
class Workspace:
    """
    Reachable tip positions over a tension box, planar.

    ``triangles`` (K, 3, 2) cover the reachable set (images of a triangulated sweep of the
    box, folds as vertices); ``segments`` (B, 2, 2) are the boundary pieces [m], and
    ``polylines`` the same chained into lines; ``shapes`` a few tension pairs to draw.
    """

    triangles: np.ndarray
    segments: np.ndarray
    polylines: tuple
    bounds: TensionBounds
    shapes: np.ndarray

    def contains(self, points, margin=0.0):
        """Return True for points (..., 2) in the set, or within ``margin`` [m] of it."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 2)
        out = np.zeros(flat.shape[0], dtype=bool)
        a, b, c = (self.triangles[:, i] for i in range(3))
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        good = np.abs(det) > 1e-30
        a, b, c, det = a[good], b[good], c[good], det[good]
        for start in range(0, flat.shape[0], 256):
            q = flat[start:start + 256, None, :]
            u = ((b[:, 1] - c[:, 1]) * (q[..., 0] - c[:, 0]) +
                 (c[:, 0] - b[:, 0]) * (q[..., 1] - c[:, 1])) / det
            v = ((c[:, 1] - a[:, 1]) * (q[..., 0] - c[:, 0]) +
                 (a[:, 0] - c[:, 0]) * (q[..., 1] - c[:, 1])) / det
            w = 1.0 - u - v
            out[start:start + 256] = ((u >= 0) & (v >= 0) & (w >= 0)).any(axis=-1)
        if margin > 0:
            out |= self.distance(flat) <= margin
        return out.reshape(p.shape[:-1])

    def distance(self, points):
        """Return the distance [m] of points (..., 2) to the boundary."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 1, 2)
        a, b = self.segments[:, 0], self.segments[:, 1]
        ab = b - a
        length2 = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
        u = np.clip(np.sum((flat - a) * ab, axis=-1) / length2, 0.0, 1.0)
        gap = flat - (a + u[..., None] * ab)
        return np.sqrt(np.sum(gap * gap, axis=-1)).min(axis=-1).reshape(p.shape[:-1])


def _lines(bounds, count):
    lo, hi = bounds.lower, bounds.upper
    drives = np.linspace(lo[0] - hi[1], hi[0] - lo[1], count)
    s_lo = np.maximum(2 * lo[0] - drives, 2 * lo[1] + drives)
    s_hi = np.minimum(2 * hi[0] - drives, 2 * hi[1] + drives)
    return drives, s_lo, np.maximum(s_hi, s_lo)


def _fold(model, d, s_a, s_b, det_a, steps=48):
    """Bisect the summed tension where det J changes sign between s_a and s_b."""
    for _ in range(steps):
        s_m = 0.5 * (s_a + s_b)
        ok, _, jac = model(np.array([(s_m + d) / 2, (s_m - d) / 2]))
        det = np.linalg.det(jac[:2]) if ok else np.nan
        if not np.isfinite(det):
            break
        if (det > 0) == (det_a > 0):
            s_a, det_a = s_m, det
        else:
            s_b = s_m
    return 0.5 * (s_a + s_b)


def _zip(fa, fb):
    """Triangles (index pairs) between two lines sampled at sorted fractions fa and fb."""
    i = j = 0
    tris = []
    while i < len(fa) - 1 or j < len(fb) - 1:
        if j == len(fb) - 1 or (i < len(fa) - 1 and fa[i + 1] <= fb[j + 1]):
            tris.append((('a', i), ('a', i + 1), ('b', j)))
            i += 1
        else:
            tris.append((('a', i), ('b', j + 1), ('b', j)))
            j += 1
    return tris


def _covered(points, triangles, own):
    """Flag points strictly inside a triangle that does not have them as a vertex."""
    a, b, c = (triangles[:, i] for i in range(3))
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    scale = np.abs(det) > 1e-24
    out = np.zeros(len(points), dtype=bool)
    for k, q in enumerate(points):
        u = ((b[:, 1] - c[:, 1]) * (q[0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (q[1] - c[:, 1]))
        v = ((c[:, 1] - a[:, 1]) * (q[0] - c[:, 0]) + (a[:, 0] - c[:, 0]) * (q[1] - c[:, 1]))
        with np.errstate(divide='ignore', invalid='ignore'):
            u, v = u / det, v / det
            w = 1.0 - u - v
        eps = 1e-7
        inside = scale & (u > eps) & (v > eps) & (w > eps) & ~own[k]
        out[k] = inside.any()
    return out


def workspace(params, *, bounds=None, directions=None, lines=161, samples=24):
    """
    Return the planar Workspace of the tip over ``bounds`` (default: for_params).

    3-D params give a Workspace3D (``workspace3d``, its default resolution).

    The box is swept on ``lines`` drives d = T1 - T2 with ``samples`` summed tensions each
    (one batch solve) plus the folds on each line (bisected with the exact Jacobian). Raises
    ValueError for bad input.
    """
    if not isinstance(params, ArmParams):
        raise ValueError('params must be an ArmParams')
    if params.spatial:
        return workspace3d(params, bounds=bounds, directions=directions)
    bounds = bounds or TensionBounds.for_params(params)
    if not isinstance(bounds, TensionBounds) or len(bounds) != N_TENDONS:
        raise ValueError(f'bounds must be a TensionBounds for {N_TENDONS} tendons')
    if not (isinstance(lines, int) and lines >= 3 and isinstance(samples, int) and
            samples >= 2):
        raise ValueError('lines must be an integer >= 3 and samples an integer >= 2')
    drives, s_lo, s_hi = _lines(bounds, lines)
    frac = np.linspace(0.0, 1.0, samples)
    model = PoseModel(params, directions)
    rows = []           # per line: (fractions, tensions (k, 2), fold flags)
    for d, a, b in zip(drives, s_lo, s_hi):
        S = a + (b - a) * frac
        dets = []
        for s in S:
            ok, _, jac = model(np.array([(s + d) / 2, (s - d) / 2]))
            dets.append(np.linalg.det(jac[:2]) if ok else np.nan)
        fr, kinds = list(frac), [0] * samples
        for j in range(samples - 1):
            if np.isfinite(dets[j]) and np.isfinite(dets[j + 1]) and \
                    (dets[j] > 0) != (dets[j + 1] > 0) and b > a:
                s_f = _fold(model, d, S[j], S[j + 1], dets[j])
                fr.append((s_f - a) / (b - a))
                kinds.append(1)
        order = np.argsort(fr, kind='stable')
        fr = np.array(fr)[order]
        S_all = a + (b - a) * fr
        tensions = np.clip(np.column_stack([(S_all + d) / 2, (S_all - d) / 2]),
                           bounds.lower, bounds.upper)
        rows.append((fr, tensions, np.array(kinds)[order]))
    offsets = np.cumsum([0] + [len(r[0]) for r in rows])
    tensions = np.concatenate([r[1] for r in rows])
    dirs = np.ones_like(tensions) if directions is None else \
        np.broadcast_to(np.asarray(directions, dtype=float), tensions.shape)
    tips = solve(params, tensions, directions=dirs).tip[:, :2]
    if not np.isfinite(tips).all():
        raise ValueError('workspace: the solve fails inside the bounds')
    tris = []
    for i in range(lines - 1):
        base = {'a': offsets[i], 'b': offsets[i + 1]}
        for tri in _zip(rows[i][0], rows[i + 1][0]):
            tris.append([base[side] + k for side, k in tri])
    tris = np.array(tris)
    triangles = tips[tris]
    segments = _boundary(tips, tris, triangles, rows, offsets)
    shapes = np.array([bounds.lower, bounds.upper * [1, 0] + bounds.lower * [0, 1],
                       bounds.upper * [0, 1] + bounds.lower * [1, 0],
                       0.5 * (bounds.lower + bounds.upper)])
    return Workspace(triangles, segments, _chain(segments), bounds, shapes)


def _boundary(tips, tris, triangles, rows, offsets):
    """Segments of the candidate curves (box edges, folds) that no other sheet covers."""
    curves = [[offsets[i] for i in range(len(rows))],                  # one tendon at min
              [offsets[i + 1] - 1 for i in range(len(rows))]]          # one at max
    curves.append([offsets[0] + k for k in range(len(rows[0][0]))])    # end caps
    curves.append([offsets[-2] + k for k in range(len(rows[-1][0]))])
    # Fold chains: the m-th fold of each line, joined while consecutive lines have one.
    chain = {}
    for i, (_, _, kinds) in enumerate(rows):
        folds = np.flatnonzero(kinds == 1)
        for m, k in enumerate(folds):
            chain.setdefault(m, []).append((i, offsets[i] + k))
    for pieces in chain.values():
        run = [pieces[0][1]]
        for (i0, _), (i1, k1) in zip(pieces, pieces[1:]):
            if i1 != i0 + 1:
                curves.append(run)
                run = []
            run.append(k1)
        curves.append(run)
    points = sorted({k for curve in curves for k in curve})
    own = np.array([(tris == k).any(axis=1) for k in points])
    covered = dict(zip(points, _covered(tips[points], triangles, own)))
    segments = [(tips[a], tips[b]) for curve in curves for a, b in zip(curve, curve[1:])
                if not covered[a] and not covered[b]]
    return np.array(segments).reshape(-1, 2, 2)


def _chain(segments):
    """Join segments sharing end points into polylines (for drawing)."""
    lines = []
    for a, b in segments:
        if lines and np.array_equal(lines[-1][-1], a):
            lines[-1].append(b)
        else:
            lines.append([a, b])
    return tuple(np.array(line) for line in lines)


# Tension sets one workspace3d solves at most (one batch: about 4 s for the 16-node
# I-Support arm, 40 s for the 41-node SoRoMoX tentacle, on one core).
MAX_POINTS = 100_000


@dataclass(frozen=True)
class Workspace3D:
    """
    Reachable tip positions over a tension box, 3-D: sampled sheets [m].

    ``points`` (faces, s, ..., s, 3) are the tips on a grid of ``tensions`` (same leading
    shape). With three or more tendons the grids are the faces of the tension box (one
    tendon at its minimum or maximum, the other n - 1 on an s^(n-1) grid; faces ordered
    tendon 1 min, max, tendon 2 min, ...): the boundary of the reachable set lies on these
    sheets (and on folds of the map inside the box, det(d tip / dT) = 0, not sampled).
    With one or two tendons the set is a curve or a surface: one grid over the whole box.
    ``shapes`` are a few tension sets to draw. Samples the solver cannot resolve (a bend
    too tight for the nodes) are NaN in ``points``, ``unsolved`` the solver's message.
    """

    points: np.ndarray
    tensions: np.ndarray
    bounds: TensionBounds
    shapes: np.ndarray
    unsolved: str = ''

    @property
    def solved(self):
        """Mask of the samples with a tip (the solve converged)."""
        return np.isfinite(self.points).all(axis=-1)

    @property
    def whole_box(self):
        """Return True when the grid covers the whole tension box (one or two tendons)."""
        return self.tensions.shape[-1] <= 2

    @property
    def spacing(self):
        """Largest distance [m] between neighbouring solved samples on a face."""
        p = self.points
        steps = [np.nanmax(np.linalg.norm(np.diff(p, axis=a), axis=-1))
                 for a in range(1, p.ndim - 1)]
        return float(max(steps))

    def distance(self, points):
        """Return the distance [m] of points (..., 3) to the nearest solved sample."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 3)
        cloud = self.points[self.solved]
        chunk = max(1, 2_000_000 // cloud.shape[0])
        gap = [np.sqrt(((flat[i:i + chunk, None] - cloud) ** 2).sum(axis=-1)).min(axis=-1)
               for i in range(0, flat.shape[0], chunk)]
        return np.concatenate(gap or [np.empty(0)]).reshape(p.shape[:-1])


def sample_count(tendons, samples):
    """Return the tension sets workspace3d solves: (1 or 2n faces) x samples^(grid dims)."""
    faces, dims = (1, tendons) if tendons <= 2 else (2 * tendons, tendons - 1)
    return faces * samples ** dims


def _grids(lo, hi, samples):
    """Tension grids (faces, s, ..., s, n): the whole box for n <= 2, else its 2n faces."""
    n = lo.size
    axes = [lo[i] + np.linspace(0.0, 1.0, samples) * (hi[i] - lo[i]) for i in range(n)]
    if n <= 2:
        return np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1)[None]
    faces = []
    for k in range(n):
        for end in (lo[k], hi[k]):
            grid = np.meshgrid(*(axes[:k] + [np.array([end])] + axes[k + 1:]), indexing='ij')
            faces.append(np.stack(grid, axis=-1).squeeze(axis=k))
    return np.stack(faces)


def workspace3d(params, *, bounds=None, directions=None, samples=21):
    """
    Return the Workspace3D of a 3-D arm with any number of tendons over ``bounds``.

    Each face of the tension box (the whole box for one or two tendons) is sampled on
    ``samples`` tensions per side, at most MAX_POINTS in all (one batch solve). Raises
    ValueError for bad input, too many samples or a solve that fails everywhere.
    """
    n = tendon_count(params)
    bounds = bounds or TensionBounds.for_params(params)
    if not isinstance(bounds, TensionBounds) or len(bounds) != n:
        raise ValueError(f'bounds must be a TensionBounds for {n} tendons')
    if not (isinstance(samples, int) and samples >= 2):
        raise ValueError('samples must be an integer >= 2')
    if sample_count(n, samples) > MAX_POINTS:
        most = max((s for s in range(2, samples) if sample_count(n, s) <= MAX_POINTS),
                   default=None)
        raise ValueError(f'samples {samples} gives {sample_count(n, samples)} tension sets for '
                         f'{n} tendons, more than {MAX_POINTS}' +
                         (f': use samples <= {most}' if most else ''))
    lo, hi = bounds.lower, bounds.upper
    tensions = _grids(lo, hi, samples)
    flat = tensions.reshape(-1, n)
    dirs = None if directions is None else \
        np.broadcast_to(np.asarray(directions, dtype=float), flat.shape)
    result = solve(params, flat, directions=dirs)
    if not result.ok.any():
        raise ValueError(f'workspace: the solve fails at every tension set inside the bounds '
                         f'({result.message})')
    tips = np.where(result.ok[:, None], result.tip[:, :3], np.nan)
    points = tips.reshape(tensions.shape[:-1] + (3,))
    shapes = np.array([lo] + [np.where(np.arange(n) == k, hi, lo) for k in range(n)] +
                      [0.5 * (lo + hi)])
    return Workspace3D(points, tensions, bounds, shapes,
                       '' if result.ok.all() else result.message)
