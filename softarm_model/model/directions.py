"""
Direction of tendon motion (pulling +1 / releasing -1) from a noisy tension history.

Friction (eq. 1) depends on the direction of impending motion. A tendon keeps its last
direction until its tension has moved back by more than ``threshold`` from the extreme it
reached, so sensor noise below the threshold never flips it. The node feeds samples one by
one to a ``DirectionTracker``; replay runs ``infer_directions`` over a whole series; both go
through the same compiled ``_advance``.
"""
import numba
import numpy as np


@numba.njit(cache=True)
def _advance(direction, extreme, tension, threshold):
    """Advance every tendon's (direction, extreme) state by one sample, in place."""
    for j in range(tension.shape[0]):
        if direction[j] > 0:
            extreme[j] = max(extreme[j], tension[j])
            if tension[j] < extreme[j] - threshold:
                direction[j] = -1.0
                extreme[j] = tension[j]
        else:
            extreme[j] = min(extreme[j], tension[j])
            if tension[j] > extreme[j] + threshold:
                direction[j] = 1.0
                extreme[j] = tension[j]


@numba.njit(cache=True)
def _series(tensions, threshold, out):
    direction = np.ones(tensions.shape[1])
    extreme = tensions[0].copy()
    for i in range(tensions.shape[0]):
        _advance(direction, extreme, tensions[i], threshold)
        out[i] = direction


def _check_threshold(threshold):
    if not np.isfinite(threshold) or threshold < 0:
        raise ValueError(f'threshold must be finite and >= 0, got {threshold!r}')
    return float(threshold)


class DirectionTracker:
    """Stateful direction inference for a live stream of tension samples."""

    def __init__(self, threshold, tendons):
        """Start with every tendon pulling (a slack arm is loaded first)."""
        self.threshold = _check_threshold(threshold)
        self.direction = np.ones(tendons)
        self.extreme = None

    def update(self, tensions):
        """Feed one sample (tendons,) and return the current directions."""
        tensions = np.asarray(tensions, dtype=float)
        if self.extreme is None:
            self.extreme = tensions.copy()
        _advance(self.direction, self.extreme, tensions, self.threshold)
        return self.direction.copy()


def infer_directions(tensions, threshold):
    """Directions (n, tendons) for a time-ordered tension series (n, tendons)."""
    tensions = np.ascontiguousarray(tensions, dtype=float)
    out = np.ones_like(tensions)
    if tensions.shape[0]:
        _series(tensions, _check_threshold(threshold), out)
    return out
