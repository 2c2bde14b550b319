"""The effect registry: one entry and its hook is all an effect needs (issue 10)."""
import numpy as np
import pytest
from softarm_model.analysis.discover import discover, Verdict
from softarm_model.analysis.recording import predict
from softarm_model.analysis.simulate import hold_profile, Noise, simulate
from softarm_model.model import ArmParams, EFFECTS, effects
from softarm_model.model.effects import Effect, lookup, registered, SensorFrame

PAPER = ArmParams()


def _scale(scale, points, phi):
    """Scale the tracker lengths by ``1 + scale`` (a toy sensor effect)."""
    return points * (1.0 + scale), phi


TOY = Effect('tracker_scale', 'scale', 'tracker_scale', 0.0, (-0.1, 0.1), 'sensor',
             'tracker lengths read 1 + scale times the true ones', hook=_scale)


def test_a_registered_toy_effect_is_simulated_predicted_and_discovered():
    """Register, simulate a recording with it, and discover finds and recovers it."""
    value = 0.04
    with registered(TOY):
        truth = TOY.apply(PAPER, value)
        assert isinstance(truth, SensorFrame) and TOY.value(truth) == value
        assert TOY.value(PAPER) == 0.0
        one = np.array([0.3, 3.0, 6.0, 9.0, 6.0, 3.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3])
        two = one[::-1].copy()
        recording = simulate(truth, *hold_profile(one, hold_s=2.0, ramp_s=1.0, second=two),
                             noise=Noise(), seed=3, description='SYNTHETIC toy effect')
        # The prediction path applies the hook: with the truth the residual is noise.
        residual = predict(truth, recording).sensor - recording.tip
        assert np.sqrt(np.nanmean(np.sum(residual[:, :2] ** 2, axis=1) / 2)) == \
            pytest.approx(Noise().tracker_m, rel=0.15)
        result = discover(recording, PAPER)
    assert 'tracker_scale' not in EFFECTS
    assert [e.name for e in result.selected_effects] == ['tracker_scale']
    found = result.selected_effects[0]
    lo, hi = found.ci95['scale']
    assert lo <= value <= hi and found.parameters['scale'] == pytest.approx(value, abs=0.004)
    assert result.verdict is Verdict.EXPLAINED
    assert result.after_scores.heldout_rmse_m < 1.1 * result.noise_floor_m


def test_kinds_and_old_spellings():
    """Kinds are clock, tension, mechanics, sensor; old kind and effect names still read."""
    assert {e.kind for e in EFFECTS.values()} == set(effects.KINDS)
    assert EFFECTS['tension_offset'].kind == 'tension'
    assert EFFECTS['tracker_registration'].kind == 'sensor'
    assert Effect('x', 'p', 'x', 0.0, (0, 1), 'measurement', '', hook=_scale).kind == 'sensor'
    assert lookup('tension_bias') is EFFECTS['tension_offset']
    assert lookup('payload_mass') is EFFECTS['tip_payload']
    with pytest.raises(ValueError, match='unknown effect'):
        lookup('no_such_effect')
    with pytest.raises(ValueError, match='kind'):
        Effect('x', 'p', 'x', 0.0, (0, 1), 'optics', '')
    with pytest.raises(ValueError, match='needs a hook'):
        effects.register(Effect('x', 'p', 'x', 0.0, (0, 1), 'sensor', ''))


def test_hooks_are_the_one_place_each_effect_acts():
    """Clock, tension and sensor hooks: stamps, tensions and poses as CONTRACT.md says."""
    p = PAPER.replace(time_offset=0.1, tension_bias=0.5)
    p = EFFECTS['tracker_registration'].apply(p, (0.1, 0.01, -0.02))
    assert effects.arm_stamps(p, [1.0, 2.0]) == pytest.approx([0.9, 1.9])
    assert effects.arm_tensions(p, np.array([[2.0, 0.3], [-0.1, 1.0]])) == \
        pytest.approx(np.array([[1.5, 0.0], [0.0, 0.5]]))
    assert effects.recorded_tensions(p, np.array([1.5, 0.0])) == pytest.approx([2.0, 0.5])
    assert effects.at_arm(p).tension_bias == 0.0 and effects.at_arm(p).time_offset == 0.1
    points, phi = effects.sensor_pose(p, np.array([[0.1, 0.0]]), np.array([0.2]))
    c, s = np.cos(0.1), np.sin(0.1)
    assert points == pytest.approx(np.array([[0.1 * c + 0.01, 0.1 * s - 0.02]]))
    assert phi == pytest.approx([0.3])
    assert effects.clock_reach(p, [0.0, 1.0]) == pytest.approx(0.5)
