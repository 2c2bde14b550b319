"""
A warm start is never worse than a cold solve (issue 21, item 2).

``solve(..., initial=...)`` solves a sample whose warm start fails again cold, in the single
solve, the batch and the Jacobian, planar and 3-D: over soft stiffnesses and tension jumps,
every sample a cold solve finds is found warm too, and to the same shape.
"""
from dataclasses import replace
import os

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from softarm_model.model import ArmParams, load_params, solve
from softarm_model.model.jacobian import jacobian

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
FILES = ('softarm.yaml', 'i_support_3t.yaml')
EXAMPLES = settings(max_examples=int(os.environ.get('SOFTARM_FUZZ_EXAMPLES', '300')) // 3,
                    deadline=None, derandomize=True)


def _params(name, ei_scale):
    return replace(load_params(os.path.join(CONFIG, name)), ei_scale=ei_scale)


def test_the_reported_soft_arm_input_is_answered_warm():
    """ei_scale 0.05: (0.5, 0.5) N after (2, 0) N was NOT_CONVERGED warm, OK cold."""
    params = replace(ArmParams(), ei_scale=0.05)
    before = solve(params, [2.0, 0.0])
    cold = solve(params, [0.5, 0.5])
    warm = solve(params, [0.5, 0.5], initial=before)
    assert before.ok and cold.ok and warm.ok
    assert np.allclose(warm.tip, cold.tip, atol=1e-7)


@pytest.mark.parametrize('name', FILES)
@EXAMPLES
@given(ei_scale=st.floats(0.01, 0.2),
       jump=st.lists(st.floats(0.0, 6.0), min_size=6, max_size=6))
def test_a_warm_single_solve_and_jacobian_are_never_worse_than_cold(name, ei_scale, jump):
    """Any soft stiffness, any jump from one OK input: warm OK wherever cold is OK."""
    params = _params(name, ei_scale)
    n = len(params.arm_tendons)
    before = solve(params, jump[:n])
    if not before.ok:
        return
    after = jump[n:2 * n]
    cold = solve(params, after)
    warm = solve(params, after, initial=before)
    tangent = jacobian(params, after, initial=before)
    if cold.ok:
        assert warm.ok and tangent.result.ok
        assert np.allclose(warm.tip[:3], cold.tip[:3], atol=1e-6)


@pytest.mark.parametrize('name', FILES)
def test_a_warm_batch_is_never_worse_than_cold_solves(name):
    """A soft arm's batch warm-started from another batch: each cold OK sample stays OK."""
    params = _params(name, 0.05)
    n = len(params.arm_tendons)
    rng = np.random.default_rng(1)
    before = solve(params, rng.uniform(0.0, 6.0, (200, n)))
    after = rng.uniform(0.0, 6.0, (200, n))
    warm = solve(params, after, initial=before)
    cold = np.array([solve(params, t).ok for t in after])
    assert cold.sum() > 100
    assert not np.any(cold & ~warm.ok)
