"""Inverse statics and the workspace: round trips, bounds, least tension, NEAREST."""
import math

import numpy as np
import pytest

from softarm_model.model import ArmParams, solve, StiffnessLaw
from softarm_model.model.inverse import inverse, InverseStatus, TensionBounds
from softarm_model.model.workspace import workspace

PAPER = ArmParams()
FRICTION = ArmParams(mu=0.1, payload_mass=0.02)


@pytest.fixture(scope='module')
def paper_workspace():
    """Return the paper module's workspace over the default bounds (0 to 11 N)."""
    return workspace(PAPER)


def grid_targets(params, bounds, count=7):
    """Tips of a tension grid inside the bounds: targets known to be reachable."""
    axes = np.linspace(bounds.minimum[0], bounds.maximum[0], count)
    pairs = np.array([(a, b) for a in axes for b in axes])
    return pairs, solve(params, pairs).tip[:, :2]


@pytest.mark.parametrize('params', [PAPER, FRICTION], ids=['paper', 'friction_payload'])
def test_round_trip_on_a_grid_inside_the_workspace(params):
    bounds = TensionBounds.for_params(params, minimum=0.2, maximum=10.0)
    _, targets = grid_targets(params, bounds)
    previous = None
    for target in targets:
        for start in (None, previous):
            answer = inverse(params, target, bounds=bounds, initial=start)
            assert answer.status == InverseStatus.REACHED, answer.message
            assert (answer.tensions >= bounds.lower).all()
            assert (answer.tensions <= bounds.upper).all()
            tip = solve(params, answer.tensions).tip[:2]
            assert np.hypot(*(tip - target)) <= 1e-6
            assert answer.distance <= 1e-9
        previous = answer


def test_round_trip_on_points_of_the_workspace(paper_workspace):
    rng = np.random.default_rng(3)
    corners = paper_workspace.triangles.reshape(-1, 2)
    low, high = corners.min(axis=0), corners.max(axis=0)
    points = low + (high - low) * rng.random((4000, 2))
    inside = paper_workspace.contains(points) & (paper_workspace.distance(points) > 2e-5)
    points = points[inside][:40]
    assert len(points) == 40
    for target in points:
        answer = inverse(PAPER, target)
        assert answer.status == InverseStatus.REACHED, (target, answer.message)
        assert np.hypot(*(solve(PAPER, answer.tensions).tip[:2] - target)) <= 1e-6


def test_least_tension_one_antagonist_at_the_pretension():
    bounds = TensionBounds.for_params(PAPER, minimum=0.5, maximum=11.0)
    for pulled in (0, 1):
        tensions = np.full(2, 0.5)
        tensions[pulled] = 6.0
        target = solve(PAPER, tensions).tip[:2]
        answer = inverse(PAPER, target, bounds=bounds)
        assert answer.status == InverseStatus.REACHED
        assert answer.tensions[1 - pulled] == pytest.approx(0.5, abs=1e-9)
        assert answer.tensions[pulled] == pytest.approx(6.0, abs=1e-5)


def test_least_tension_among_two_solutions():
    # S / AE(S) is not monotonic (eq. 36): (5, 2) and a lower pair put the tip at one place.
    target = solve(PAPER, [5.0, 2.0]).tip[:2]
    answer = inverse(PAPER, target)
    assert answer.status == InverseStatus.REACHED
    assert answer.tensions.sum() < 7.0 - 1.0
    assert np.hypot(*(solve(PAPER, answer.tensions).tip[:2] - target)) <= 1e-6


def test_redundant_tensions_take_the_least_total():
    # Nearly inextensible, no gravity, EI constant: the tip depends on T1 - T2 only, so any
    # pair with that drive reaches it; the least total leaves tendon 2 at its minimum.
    params = ArmParams(gravity=(0.0, 0.0), ei=StiffnessLaw.constant(0.03),
                       ae=StiffnessLaw.constant(1e12))
    bounds = TensionBounds((0.3, 0.3), (10.0, 10.0))
    target = solve(params, [7.0, 4.0]).tip[:2]
    answer = inverse(params, target, bounds=bounds, initial=[7.0, 4.0])
    assert answer.status == InverseStatus.REACHED
    np.testing.assert_allclose(answer.tensions, [3.3, 0.3], atol=1e-6)


def test_angle_target():
    target = solve(PAPER, [6.0, 1.0]).tip
    answer = inverse(PAPER, target[:2], phi=target[2])
    assert answer.status == InverseStatus.REACHED
    assert answer.angle_error <= 1e-8
    np.testing.assert_allclose(answer.tensions, [6.0, 1.0], atol=1e-5)
    other = inverse(PAPER, target[:2], phi=target[2] + 0.3)
    assert other.status == InverseStatus.NEAREST and other.angle_error > 0.05


def test_outside_gives_nearest_on_the_boundary(paper_workspace):
    ws = paper_workspace
    # Beyond the far edge (radially out from tips with one tendon slack), and past the caps.
    edge = solve(PAPER, [[3.0, 0.0], [8.0, 0.0], [0.0, 5.0], [11.0, 0.0], [0.0, 11.0]]).tip
    targets = [tip[:2] * (1.0 + grow) for tip, grow in zip(edge, (0.03, 0.05, 0.02, 0.1, 0.1))]
    for target in targets:
        assert not ws.contains(target)
        answer = inverse(PAPER, target)
        assert answer.status == InverseStatus.NEAREST, answer.message
        assert answer.distance == pytest.approx(ws.distance(target), abs=1e-5)
        assert ws.distance(answer.pose[:2]) <= 1e-5
        assert math.hypot(*(answer.pose[:2] - target)) == pytest.approx(answer.distance)
        np.testing.assert_allclose(solve(PAPER, answer.tensions).tip[:2], answer.pose[:2],
                                   atol=1e-9)


def test_outside_inward_gives_nearest_at_the_fold(paper_workspace):
    answer = inverse(PAPER, [0.14, 0.0])
    assert answer.status == InverseStatus.NEAREST
    assert answer.distance == pytest.approx(paper_workspace.distance([0.14, 0.0]), abs=1e-5)
    assert answer.tensions[0] == pytest.approx(answer.tensions[1], abs=1e-6)
    # Toward the base from the inner side: the nearest poses lie on the fold (det J = 0).
    for target in ([0.141451, 0.033815], [0.143674, -0.007697], [0.136747, -0.038965]):
        answer = inverse(PAPER, target)
        assert answer.status == InverseStatus.NEAREST, answer.message
        assert answer.distance == pytest.approx(paper_workspace.distance(target), abs=1e-5)
        assert paper_workspace.distance(answer.pose[:2]) <= 1e-5
        assert abs(np.linalg.det(answer.jacobian[:2])) <= 1e-3 * np.abs(
            answer.jacobian[:2]).max() ** 2


def test_bounds_are_respected_for_an_unreachable_pull():
    bounds = TensionBounds((0.0, 0.0), (4.0, 4.0))
    target = solve(PAPER, [9.0, 0.0]).tip[:2]
    answer = inverse(PAPER, target, bounds=bounds)
    assert answer.status == InverseStatus.NEAREST
    np.testing.assert_allclose(answer.tensions, [4.0, 0.0], atol=1e-9)


def test_every_grid_tip_lies_in_the_workspace(paper_workspace):
    _, tips = grid_targets(PAPER, paper_workspace.bounds, count=23)
    assert paper_workspace.contains(tips, margin=5e-6).all()


def test_warm_start_is_cheaper():
    a = inverse(PAPER, solve(PAPER, [5.0, 0.5]).tip[:2])
    b_cold = inverse(PAPER, solve(PAPER, [5.1, 0.5]).tip[:2])
    b_warm = inverse(PAPER, solve(PAPER, [5.1, 0.5]).tip[:2], initial=a)
    assert b_warm.status == b_cold.status == InverseStatus.REACHED
    assert b_warm.iterations < b_cold.iterations
    np.testing.assert_allclose(b_warm.tensions, b_cold.tensions, atol=1e-5)


@pytest.mark.parametrize('kwargs, fragment', [
    ({'target': [0.1]}, 'target'),
    ({'target': [math.nan, 0.0]}, 'finite'),
    ({'target': [0.1, 0.0], 'phi': math.inf}, 'finite'),
    ({'target': [0.1, 0.0], 'bounds': TensionBounds((0, 0, 0), (1, 1, 1))}, 'tendons'),
    ({'target': [0.1, 0.0], 'initial': [1.0]}, 'initial'),
    ({'target': [0.1, 0.0], 'tolerance': 0.0}, 'tolerance'),
])
def test_bad_input_raises(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        inverse(PAPER, **kwargs)


@pytest.mark.parametrize('minimum, maximum, fragment', [
    ((1.0, 1.0), (0.5, 2.0), 'minimum < maximum'),
    ((-1.0,), (2.0,), 'minimum < maximum'),
    ((0.0, 0.0), (1.0, 1.0, 1.0), 'tendons'),
    ((0.0,), (math.inf,), 'finite'),
])
def test_bad_bounds_raise(minimum, maximum, fragment):
    with pytest.raises(ValueError, match=fragment):
        TensionBounds(minimum, maximum)
