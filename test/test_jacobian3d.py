"""The 3-D tip and marker Jacobian from the tangent-linear solve, against central differences."""
import dataclasses
import os

import numpy as np
import pytest

from softarm_model.model import load_params, solve
from softarm_model.model.jacobian import jacobian, SPATIAL_ROWS, SpatialPoseModel

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
STEP = 1e-4       # N
# Not at equal tensions: there the bending drive |moment| has a kink (the derivative is the
# one-sided limit the tangent gives, central differences carry an O(STEP) error).


def _params(name, **changes):
    params = load_params(os.path.join(CONFIG, name))
    return params.replace(tolerance=1e-13, max_iterations=200, **changes)


CASES = {
    'i_support': ('i_support_3t.yaml', {}),
    'i_support_friction_tilt': ('i_support_3t.yaml',
                                {'mu': 0.2, 'gravity': (8.0, 3.0, -4.0)}),
    'i_support_payload_bias': ('i_support_3t.yaml',
                               {'payload_mass': 0.02, 'tension_bias': 0.1, 'ei_scale': 1.2}),
    'soromox': ('soromox.yaml', {}),
    'soromox_friction': ('soromox.yaml', {'mu': 0.15, 'gravity': (9.0, 0.0, 3.0)}),
}
TENSIONS = {
    3: [(4.0, 1.0, 0.5), (0.5, 6.0, 2.0), (2.0, 2.5, 7.0)],
    2: [(1.5, 0.2), (0.3, 2.5), (1.0, 1.2)],
}


def central(params, tensions, directions):
    """Central differences of tip position, tip rotation and marker points (reference)."""
    n = len(tensions)
    tip = np.empty((6, n))
    marks = np.empty((len(params.markers), 3, n))
    for i in range(n):
        up, down = np.array(tensions, float), np.array(tensions, float)
        up[i] += STEP
        down[i] -= STEP
        a = solve(params, up, directions=directions)
        b = solve(params, down, directions=directions)
        assert a.ok and b.ok
        tip[:3, i] = (a.tip[:3] - b.tip[:3]) / (2 * STEP)
        rel = a.rotation[-1] @ b.rotation[-1].T
        tip[3:, i] = 0.5 * np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0],
                                     rel[1, 0] - rel[0, 1]]) / (2 * STEP)
        if params.markers:
            marks[:, :, i] = (a.markers - b.markers) / (2 * STEP)
    return tip, marks


@pytest.mark.parametrize('name', CASES)
def test_jacobian3d_matches_central_differences(name):
    params = _params(CASES[name][0], **CASES[name][1])
    n = len(params.tendon_names)
    for tensions in TENSIONS[n]:
        for directions in [(1,) * n, (1, -1) + (1,) * (n - 2)]:
            J = jacobian(params, tensions, directions=directions)
            assert J.ok and J.rows == SPATIAL_ROWS and J.matrix.shape == (6, n)
            np.testing.assert_array_equal(J.tip, J.result.tip)
            tip, marks = central(params, tensions, directions)
            scale = np.abs(tip).max()
            assert np.abs(J.matrix - tip).max() <= 1e-6 * scale, (tensions, directions)
            if params.markers:
                assert J.markers.shape == marks.shape
                assert np.abs(J.markers - marks).max() <= 1e-6 * np.abs(marks).max()


def test_pose_model_agrees_with_jacobian():
    """The inverse's forward map: tip and tangent, d/dT from the same tangents (omega x t)."""
    params = _params('i_support_3t.yaml', mu=0.1)
    model = SpatialPoseModel(params, directions=(1, -1, 1))
    for tensions in TENSIONS[3]:
        ok, pose, jac = model(np.array(tensions))
        J = jacobian(params, tensions, directions=(1, -1, 1))
        t = J.result.rotation[-1][:, 0]
        assert ok and model.rows == ('x', 'y', 'z', 'tx', 'ty', 'tz')
        np.testing.assert_allclose(pose[:3], J.tip[:3], atol=1e-12)
        np.testing.assert_allclose(pose[3:], t, atol=1e-9)
        np.testing.assert_allclose(jac[:3], J.matrix[:3], rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(jac[3:], np.cross(J.matrix[3:], t, axis=0), rtol=1e-7,
                                   atol=1e-12)


def test_reuses_a_result_and_refuses_arc_markers():
    params = _params('soromox.yaml')
    result = solve(params, (1.0, 0.5))
    J = jacobian(params, (1.0, 0.5), result=result)
    assert J.result is result and J.markers.shape == (4, 3, 2)
    np.testing.assert_array_equal(J.matrix, jacobian(params, (1.0, 0.5)).matrix)
    with pytest.raises(ValueError, match='marker_points'):
        jacobian(params, (1.0, 0.5), markers=[0.1])
    with pytest.raises(ValueError, match=r'shape \(3,\)'):
        jacobian(_params('i_support_3t.yaml'), (1.0, 0.5))


@pytest.mark.parametrize('config', ['soromox.yaml', 'i_support_3t.yaml'])
def test_jacobian3d_carries_the_tendon_gains(config):
    """The derivative by measured tension includes each tendon gain (effect tendon_gain)."""
    params = _params(config)
    gains = (1.0, 1.3, 0.8)[:len(params.tendons)]
    params = params.replace(tendons=tuple(dataclasses.replace(t, gain=g)
                                          for t, g in zip(params.tendons, gains)))
    tensions = TENSIONS[len(gains)][0]
    J = jacobian(params, tensions)
    tip, _ = central(params, tensions, None)
    assert J.ok and np.abs(J.matrix - tip).max() <= 1e-6 * np.abs(tip).max()
    plain = jacobian(_params(config), np.multiply(tensions, gains))
    np.testing.assert_allclose(J.matrix, plain.matrix * np.array(gains), rtol=1e-6,
                               atol=1e-9 * np.abs(tip).max())
