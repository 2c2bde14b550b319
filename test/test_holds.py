"""The hold detector counts tendons from the recording, and finds only steady plateaus."""
import numpy as np

from softarm_model.analysis.holds import find_holds
from softarm_model.analysis.recording import Recording


def _staircase(tendons, moving, rate_hz=100.0):
    """Three 2 s plateaus joined by 1 s ramps on tendon ``moving``; the others stay flat."""
    t = np.arange(0.0, 9.0, 1.0 / rate_hz)
    level = np.interp(t, [0, 2, 3, 5, 6, 9], [0, 0, 1, 1, 2, 2])
    tensions = np.full((t.size, tendons), 0.5)
    tensions[:, moving] += level
    tip = np.zeros((t.size, 3))
    return Recording(t, tensions, t, tip, np.zeros(t.size))


def test_a_ramp_on_any_one_of_three_tendons_splits_the_holds():
    for moving in range(3):
        holds = find_holds(_staircase(3, moving))
        assert len(holds) == 3
        means = np.array([h.tensions for h in holds])
        np.testing.assert_allclose(means[:, moving], [0.5, 1.5, 2.5], atol=1e-9)
        assert all(h.tensions.shape == (3,) for h in holds)


def test_per_tendon_tolerance_is_one_entry_per_tendon():
    rec = _staircase(4, 3)
    loose = find_holds(rec, tolerance_n=[0.05, 0.05, 0.05, 10.0])
    strict = find_holds(rec, tolerance_n=0.05)
    assert len(loose) == 1 and len(strict) == 3
