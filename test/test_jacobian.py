"""The tip Jacobian from the tangent-linear solve, checked against central differences."""
import numpy as np
import pytest

from softarm_model.model import ArmParams, solve, StiffnessLaw
from softarm_model.model.jacobian import jacobian, PoseModel

# Tight shooting tolerance so the central differences are not limited by the solve.
TIGHT = ArmParams(tolerance=1e-14)
CASES = {
    'paper': TIGHT,
    'friction': TIGHT.replace(mu=0.15),
    'payload_tilt': TIGHT.replace(payload_mass=0.03, base_tilt=0.3),
    'no_gravity_constant_laws': TIGHT.replace(gravity=(0.0, 0.0),
                                              ei=StiffnessLaw.constant(0.03),
                                              ae=StiffnessLaw.constant(200.0)),
    'bias_scale_sensor': TIGHT.replace(tension_bias=0.2, ei_scale=1.3, sensor_offset=0.01),
}
TENSIONS = [(5.0, 1.0), (2.0, 7.0), (8.0, 0.5), (3.0, 3.5), (0.8, 0.3)]
MARKERS = [0.0, 0.05, 0.1234, 0.15]
STEP = 1e-4       # N


def central(params, tensions, directions):
    """Central differences of the tip pose and the markers (the test's reference only)."""
    tip, marks = np.empty((3, 2)), np.empty((len(MARKERS), 2, 2))
    for i in range(2):
        up, down = np.array(tensions, float), np.array(tensions, float)
        up[i] += STEP
        down[i] -= STEP
        a = solve(params, up, directions=directions)
        b = solve(params, down, directions=directions)
        tip[:, i] = (a.tip - b.tip) / (2 * STEP)
        marks[:, :, i] = (a.points_at(MARKERS) - b.points_at(MARKERS)) / (2 * STEP)
    return tip, marks


@pytest.mark.parametrize('name', CASES)
@pytest.mark.parametrize('tensions', TENSIONS)
@pytest.mark.parametrize('directions', [(1, 1), (1, -1), (-1, -1)])
def test_jacobian_matches_central_differences(name, tensions, directions):
    params = CASES[name]
    J = jacobian(params, tensions, directions=directions, markers=MARKERS)
    assert J.ok and J.rows == ('x', 'y', 'phi')
    np.testing.assert_array_equal(J.tip, J.result.tip)
    tip, marks = central(params, tensions, directions)
    scale = np.abs(tip).max(axis=1, keepdims=True)
    assert np.abs(J.matrix - tip).max() <= 1e-6 * np.abs(tip).max()
    assert (np.abs(J.matrix - tip) <= 1e-6 * scale).all()
    assert np.abs(J.markers - marks).max() <= 1e-6 * np.abs(marks).max()
    assert np.abs(J.markers[0]).max() == 0.0        # the clamped base never moves


def test_pulling_tendon_1_bends_toward_plus_y():
    J = jacobian(ArmParams(), [4.0, 0.0])
    assert J.matrix[1, 0] > 0 > J.matrix[1, 1]
    assert J.matrix[2, 0] > 0 > J.matrix[2, 1]


def test_bias_blocks_a_tendon_below_it():
    params = ArmParams(tension_bias=0.5)
    J = jacobian(params, [3.0, 0.2])
    assert J.matrix[:, 1].tolist() == [0.0, 0.0, 0.0] and abs(J.matrix[1, 0]) > 1e-3


def test_pose_model_equals_solve_and_jacobian():
    params = ArmParams(mu=0.1)
    model = PoseModel(params, directions=(1, -1))
    for tensions in ([5.0, 1.0], [5.2, 1.1], [0.0, 6.0]):
        ok, tip, jac = model(np.array(tensions))
        J = jacobian(params, tensions, directions=(1, -1))
        assert ok
        np.testing.assert_allclose(tip, J.tip, rtol=0, atol=1e-9)   # both within tolerance
        np.testing.assert_allclose(jac, J.matrix, rtol=1e-6, atol=1e-12)


def test_failed_solve_gives_nan_not_a_derivative():
    J = jacobian(ArmParams(max_iterations=1), [9.0, 0.0])
    assert not J.ok and np.isnan(J.matrix).all() and np.isnan(J.tip).all()


@pytest.mark.parametrize('tensions, markers, fragment', [
    ([1.0, 2.0, 3.0], (), 'tensions'),
    ([[1.0, 2.0]], (), 'one set'),
    ([-1.0, 0.0], (), 'non-negative'),
    ([1.0, 0.0], (0.2,), 'arc lengths'),
])
def test_bad_input_raises(tensions, markers, fragment):
    with pytest.raises(ValueError, match=fragment):
        jacobian(ArmParams(), tensions, markers=markers)
