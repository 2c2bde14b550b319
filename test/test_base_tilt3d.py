"""base_tilt on a 3-D arm: the gravity rotation vector (0, angle_y, angle), and its limits."""
import math
import os

import numpy as np
import pytest

from softarm_model.model import ArmParams, EFFECTS, load_params, solve
from softarm_model.model.effects import rotation_matrix

I_SUPPORT_3T = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            'config', 'i_support_3t.yaml')


def test_zero_y_angle_is_the_planar_rotation_exactly():
    """With angle_y = 0 the 3-D tilt is the planar rotation about z, bit for bit."""
    for tilt in (0.0, 0.1, -0.3):
        planar = ArmParams(base_tilt=tilt)
        c, s = math.cos(tilt), math.sin(tilt)
        assert planar.gravity_vector3 == (c * 9.81, s * 9.81, 0.0)
        assert not planar.spatial


def test_tilt_is_the_rotation_of_its_vector():
    """Gravity is R(0, angle_y, angle) g (Rodrigues), its magnitude kept."""
    arm = load_params(I_SUPPORT_3T)
    g = np.array(arm.gravity)
    for angle, angle_y in ((0.08, 0.05), (-0.2, 0.3), (0.0, -0.1)):
        tilted = arm.replace(base_tilt=angle, base_tilt_y=angle_y)
        want = rotation_matrix((0.0, angle_y, angle)) @ g
        np.testing.assert_allclose(tilted.gravity_vector3, want, rtol=0, atol=1e-14)
        assert np.linalg.norm(tilted.gravity_vector3) == pytest.approx(9.81, abs=1e-12)
    # About y alone, gravity along +x turns toward -z (right hand): the hanging arm swings.
    gx, gy, gz = arm.replace(base_tilt_y=0.1).gravity_vector3
    assert gy == 0.0 and gz == pytest.approx(-9.81 * math.sin(0.1), rel=1e-12)


def test_a_y_tilt_makes_a_planar_arm_spatial_and_moves_its_tip_out_of_plane():
    """Gravity out of the bending plane needs the 3-D model; the tip leaves the plane."""
    arm = ArmParams(base_tilt_y=0.2)
    assert arm.spatial
    result = solve(arm, [4.0, 0.0])
    assert result.ok and result.spatial
    assert result.tip[2] < -1e-4       # gravity has a -z component: the tip sags toward -z


def test_the_effect_has_two_parameters_on_a_3d_arm_and_one_planar():
    """One registry entry: angle_rad planar; angle_rad and angle_y_rad in 3-D."""
    effect = EFFECTS['base_tilt']
    arm = load_params(I_SUPPORT_3T)
    assert [p.parameter for p in effect.parts_of(ArmParams())] == ['angle_rad']
    assert [p.parameter for p in effect.parts_of(arm)] == ['angle_rad', 'angle_y_rad']
    tilted = effect.apply(arm, (0.08, 0.05))
    assert (tilted.base_tilt, tilted.base_tilt_y) == (0.08, 0.05)
    with pytest.raises(ValueError, match='takes 2 values for a 3-D arm'):
        effect.apply(arm, 0.08)
