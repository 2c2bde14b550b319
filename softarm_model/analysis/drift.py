"""
A true arm whose parameters change over a recording (``softarm simulate --drift``).

Silicone warms and softens, a load cell's zero wanders: ``Drift`` moves one scalar parameter
(model.scalars) linearly from ``start`` to ``end`` over the recording. The simulator applies
the truth in ``DRIFT_CHUNKS`` equal spans of time, each at the value of its middle, so a
batch of samples is solved with one params (the steps are 1/200 of the change).
"""
import dataclasses
from dataclasses import dataclass

import numpy as np

from softarm_model.model.solver import SolveResult

DRIFT_CHUNKS = 200


@dataclass(frozen=True)
class Drift:
    """One true parameter (a model.scalars.Scalar) going linearly from start to end."""

    parameter: object
    start: float
    end: float

    def at(self, fraction):
        """Return the value a ``fraction`` (0 to 1) of the way through the recording."""
        return self.start + (self.end - self.start) * float(fraction)

    def describe(self):
        """Return ``name start->end`` for descriptions."""
        return f'{self.parameter.name} {self.start:g}->{self.end:g}'


class DriftingTruth:
    """The true params at any time of a recording from ``first`` to ``last`` [s]."""

    def __init__(self, truth, drifts=(), first=0.0, last=1.0, chunks=DRIFT_CHUNKS):
        """Hold the truth at ``first``; ``drifts`` move it until ``last``."""
        self.truth, self.drifts = truth, tuple(drifts)
        self.first, self.span = float(first), max(float(last) - float(first), 1e-12)
        self.chunks = int(chunks)
        for d in self.drifts:
            lo, hi = d.parameter.bounds
            for value in (d.start, d.end):
                if not lo <= value <= hi:
                    raise ValueError(f'--drift {d.parameter.name}: {value:g} is outside its '
                                     f'bounds [{lo:g}, {hi:g}]')

    def params_at(self, fraction):
        """Return the truth a ``fraction`` of the way through (0 at first, 1 at last)."""
        params = self.truth
        for d in self.drifts:
            params = d.parameter.apply(params, d.at(fraction))
        return params

    def chunk_of(self, stamps):
        """Return the chunk index of each stamp (clipped to the recording)."""
        fraction = (np.asarray(stamps, dtype=float) - self.first) / self.span
        return np.clip(np.floor(fraction * self.chunks).astype(int), 0, self.chunks - 1)

    def over(self, stamps, fn, *arrays):
        """
        Return ``fn(params, *arrays)`` with the truth in force at each row's stamp.

        Without drifts: ``fn(truth, *arrays)``. With them, the rows are split by chunk,
        ``fn`` runs per chunk on its rows, and the outputs (arrays, tuples of arrays or None,
        or a batch SolveResult) are put back in row order.
        """
        if not self.drifts:
            return fn(self.truth, *arrays)
        chunk = self.chunk_of(stamps)
        rows, parts = [], []
        for k in np.unique(chunk):
            index = np.flatnonzero(chunk == k)
            params = self.params_at((k + 0.5) / self.chunks)
            parts.append(fn(params, *(a[index] for a in arrays)))
            rows.append(index)
        order = np.argsort(np.concatenate(rows), kind='stable')
        return _join(parts, order)


def _join(parts, order):
    """Concatenate per-chunk outputs along the rows and reorder them by ``order``."""
    first = parts[0]
    if first is None:
        return None
    if isinstance(first, tuple):
        return tuple(_join([p[i] for p in parts], order) for i in range(len(first)))
    if isinstance(first, SolveResult):
        changes = {}
        for f in dataclasses.fields(first):
            value = getattr(first, f.name)
            if f.name != 'X' and isinstance(value, np.ndarray) and value.ndim:
                changes[f.name] = np.concatenate([getattr(p, f.name) for p in parts])[order]
        return dataclasses.replace(first, **changes)
    return np.concatenate([np.asarray(p) for p in parts])[order]
