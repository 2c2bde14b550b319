"""
Direction of tendon motion (pulling +1 / releasing -1) from a noisy tension history.

Friction (eq. 1) depends on the direction of impending motion. A tendon keeps its last
direction until its tension has moved back by more than ``threshold`` from the extreme it
reached, so sensor noise below the threshold never flips it. The node uses the stateful
tracker; replay uses ``infer_directions`` on a whole series; both share ``step``.
"""
import numpy as np


def step(direction, extreme, tension, threshold):
    """Advance the hysteresis state by one sample; all arrays of shape (tendons,)."""
    direction = direction.copy()
    extreme = np.where(direction > 0, np.maximum(extreme, tension),
                       np.minimum(extreme, tension))
    flip = np.where(direction > 0, tension < extreme - threshold,
                    tension > extreme + threshold)
    direction[flip] = -direction[flip]
    extreme = np.where(flip, tension, extreme)
    return direction, extreme


class DirectionTracker:
    """Stateful direction inference for a live stream of tension samples."""

    def __init__(self, threshold, tendons=2):
        """Start with every tendon pulling (a slack arm is loaded first)."""
        if not np.isfinite(threshold) or threshold < 0:
            raise ValueError(f'threshold must be finite and >= 0, got {threshold!r}')
        self.threshold = float(threshold)
        self.direction = np.ones(tendons)
        self.extreme = None

    def update(self, tensions):
        """Feed one sample (tendons,) and return the current directions."""
        tensions = np.asarray(tensions, dtype=float)
        if self.extreme is None:
            self.extreme = tensions.copy()
        self.direction, self.extreme = step(self.direction, self.extreme, tensions,
                                            self.threshold)
        return self.direction.copy()


def infer_directions(tensions, threshold):
    """Directions (n, tendons) for a time-ordered tension series (n, tendons)."""
    tensions = np.asarray(tensions, dtype=float)
    tracker = DirectionTracker(threshold, tensions.shape[1])
    out = np.empty_like(tensions)
    for i, sample in enumerate(tensions):
        out[i] = tracker.update(sample)
    return out
