"""Direction-of-motion inference: hysteresis against noise, flips on real reversals."""
import numpy as np
import pytest

from softarm_model.model.directions import DirectionTracker, infer_directions


def test_noise_below_threshold_never_flips():
    """A noisy hold (range below the threshold) keeps the loading direction."""
    rng = np.random.default_rng(0)
    hold = 5.0 + rng.uniform(-0.1, 0.1, size=(5000, 2))
    assert np.all(infer_directions(hold, threshold=0.3) == 1.0)


def test_reversal_flips_after_threshold_and_back():
    """Up, down, up: the direction flips once the tension moved back by the threshold."""
    t = np.concatenate([np.linspace(0, 10, 101), np.linspace(10, 2, 81)[1:],
                        np.linspace(2, 6, 41)[1:]])
    d = infer_directions(np.column_stack([t, np.zeros_like(t)]), threshold=0.3)[:, 0]
    assert np.all(d[:101] == 1)
    first_release = np.flatnonzero(d == -1)[0]
    assert t[first_release] == pytest.approx(10 - 0.4)     # first sample beyond 0.3 N
    assert np.all(d[first_release:180] == -1)
    assert t[np.flatnonzero(d[180:] == 1)[0] + 180] == pytest.approx(2.4)


def test_tracker_matches_series():
    """Feeding samples one by one (the node) equals the series (replay)."""
    rng = np.random.default_rng(1)
    series = np.cumsum(rng.normal(0, 0.2, size=(400, 2)), axis=0) + 5
    tracker = DirectionTracker(0.5, 2)
    one_by_one = np.array([tracker.update(s) for s in series])
    np.testing.assert_array_equal(one_by_one, infer_directions(series, 0.5))


def test_bad_threshold():
    """A negative or non-finite threshold is rejected."""
    with pytest.raises(ValueError, match='threshold'):
        DirectionTracker(-1.0, 2)
    with pytest.raises(ValueError, match='threshold'):
        infer_directions(np.zeros((3, 2)), float('nan'))
