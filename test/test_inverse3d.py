"""Inverse statics and the sampled workspace surface of the 3-tendon arm."""
import os

import numpy as np
import pytest

from softarm_model.model import load_params, solve
from softarm_model.model.inverse import inverse, InverseStatus, TensionBounds
from softarm_model.model.workspace import workspace, Workspace3D

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
PARAMS = load_params(os.path.join(CONFIG, 'i_support_3t.yaml'))
# Targets made by solving known tensions inside the default bounds (0 .. 11 N).
KNOWN = [(4.0, 1.0, 0.0), (0.0, 6.0, 2.0), (3.0, 0.0, 7.0), (2.0, 2.5, 7.0),
         (10.0, 0.5, 0.1), (1.0, 1.0, 1.5), (0.3, 0.2, 0.0)]


@pytest.fixture(scope='module')
def surface():
    return workspace(PARAMS)


@pytest.mark.parametrize('tensions', KNOWN)
def test_round_trip_lands_on_the_target(tensions):
    target = solve(PARAMS, tensions).tip[:3]
    answer = inverse(PARAMS, target)
    assert answer.status == InverseStatus.REACHED, answer.message
    assert answer.rows == ('x', 'y', 'z', 'tx', 'ty', 'tz')
    back = solve(PARAMS, answer.tensions)
    assert np.linalg.norm(back.tip[:3] - target) <= 1e-6
    np.testing.assert_allclose(answer.pose[:3], back.tip[:3], atol=1e-12)
    np.testing.assert_allclose(answer.pose[3:], back.rotation[-1][:, 0], atol=1e-9)
    assert (answer.tensions >= 0.0).all() and (answer.tensions <= 11.0).all()


def test_one_tendon_at_the_pretension_comes_back():
    """Two tendons above the pretension: the inverse finds those, the third at its minimum."""
    bounds = TensionBounds.for_params(PARAMS, minimum=0.5)
    for tensions in [(4.0, 1.5, 0.5), (0.5, 6.0, 2.0), (3.0, 0.5, 7.0)]:
        target = solve(PARAMS, tensions).tip[:3]
        answer = inverse(PARAMS, target, bounds=bounds)
        assert answer.status == InverseStatus.REACHED
        np.testing.assert_allclose(answer.tensions, tensions, atol=1e-5)
        assert np.count_nonzero(answer.tensions > 0.5 + 1e-6) == 2


def test_warm_start_along_a_path():
    path = [solve(PARAMS, (2.0 + 0.1 * k, 1.0, 0.2 * k)).tip[:3] for k in range(6)]
    previous = inverse(PARAMS, path[0])
    for target in path[1:]:
        answer = inverse(PARAMS, target, initial=previous)
        assert answer.status == InverseStatus.REACHED
        assert np.linalg.norm(solve(PARAMS, answer.tensions).tip[:3] - target) <= 1e-6
        assert answer.iterations <= 6
        previous = answer


def test_bounds_are_respected():
    bounds = TensionBounds((0.2, 0.2, 0.2), (3.0, 11.0, 11.0))
    target = solve(PARAMS, (6.0, 0.2, 0.2)).tip[:3]     # needs tendon 1 above 3 N
    answer = inverse(PARAMS, target, bounds=bounds)
    assert answer.status == InverseStatus.NEAREST
    assert (answer.tensions >= 0.2 - 1e-12).all() and (answer.tensions <= bounds.upper).all()
    assert answer.tensions[0] == pytest.approx(3.0)
    assert answer.distance > 1e-3


def test_outside_gives_nearest_on_the_surface(surface):
    assert isinstance(surface, Workspace3D)
    assert surface.points.shape == (6, 21, 21, 3)
    spacing = surface.spacing
    for target in [(0.10, 0.10, 0.0), (0.12, -0.04, 0.09), (0.16, 0.0, 0.0)]:
        answer = inverse(PARAMS, target)
        assert answer.status == InverseStatus.NEAREST, answer.message
        sampled = float(surface.distance(np.array(target)))
        # The sampled points are reachable, so the nearest pose is no farther; the samples
        # lie within one spacing of it.
        assert answer.distance <= sampled + 1e-9
        assert sampled - answer.distance <= spacing
        reached = solve(PARAMS, answer.tensions).tip[:3]
        assert np.linalg.norm(reached - target) == pytest.approx(answer.distance, abs=1e-9)


def test_tip_direction_target():
    result = solve(PARAMS, (3.0, 0.5, 1.0))
    target, tangent = result.tip[:3], result.rotation[-1][:, 0]
    answer = inverse(PARAMS, target, direction=tangent)
    assert answer.status == InverseStatus.REACHED
    assert answer.angle_error <= 1e-6
    np.testing.assert_allclose(answer.tensions, (3.0, 0.5, 1.0), atol=1e-5)


def test_bad_targets_are_refused():
    with pytest.raises(ValueError, match='target'):
        inverse(PARAMS, (0.1, 0.0))
    with pytest.raises(ValueError, match='phi'):
        inverse(PARAMS, (0.1, 0.0, 0.0), phi=0.1)
    with pytest.raises(ValueError, match='direction'):
        inverse(PARAMS, (0.1, 0.0, 0.0), direction=(0, 0, 0))
