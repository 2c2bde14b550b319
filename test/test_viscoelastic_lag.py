"""The rate-dependent catalog effect viscoelastic_lag: a first-order lag of the tensions."""
import os

import numpy as np
import pytest

from softarm_model.analysis.discover import discover
from softarm_model.analysis.recording import predict
from softarm_model.analysis.simulate import hold_profile, Noise, simulate, sweep_levels
from softarm_model.bag import read_recording
from softarm_model.cli import main
from softarm_model.model import ArmParams, EFFECTS, effects, load_params, save_params
from softarm_model.model.lag import first_order_lag

PAPER = ArmParams()
LAG = EFFECTS['viscoelastic_lag']
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _piecewise_linear(stamps, knots_t, knots_v):
    return np.stack([np.interp(stamps, knots_t, v) for v in knots_v], axis=-1)


def _rms(residual):
    return float(np.sqrt(np.nanmean(np.sum(residual[:, :2] ** 2, axis=1) / 2)))


def test_the_catalog_entry():
    """Kind history, parameter tau_s, null 0, an ArmParams field a params file carries."""
    assert LAG.kind == 'history' and LAG.parameter == 'tau_s' and LAG.null == 0.0
    assert LAG.bounds[0] == 0.0 and LAG.bounds[1] >= 2.0
    on = LAG.apply(PAPER, 1.5)
    assert isinstance(on, ArmParams) and LAG.value(on) == 1.5 and LAG.value(PAPER) == 0.0
    with pytest.raises(ValueError, match='viscoelastic_tau'):
        PAPER.replace(viscoelastic_tau=-0.1)


def test_params_file_round_trip(tmp_path):
    """A params file carries the time constant; a negative one is refused by name."""
    path = tmp_path / 'lagged.yaml'
    params = PAPER.replace(viscoelastic_tau=1.25, mu=0.05)
    save_params(params, str(path))
    assert 'viscoelastic_tau: 1.25' in path.read_text()
    assert load_params(str(path)) == params
    path.write_text(path.read_text().replace('viscoelastic_tau: 1.25', 'viscoelastic_tau: -1'))
    with pytest.raises(ValueError, match='viscoelastic_tau'):
        load_params(str(path))


def test_step_response_is_one_minus_exp():
    """A unit step (a jump at one stamp) reaches the arm as 1 - exp(-t / tau) at the stamps."""
    tau = 1.3
    after = np.concatenate([np.arange(0.0, 8.0, 0.01), np.sort(np.random.default_rng(1)
                                                               .uniform(8.0, 12.0, 300))])
    stamps = np.concatenate([[-2.0, 0.0], after])     # 0 N until t = 0, then 1 N
    series = np.where(np.arange(stamps.size) >= 2, 1.0, 0.0)[:, None]
    lagged = first_order_lag(tau, stamps, series)
    np.testing.assert_allclose(lagged[2:, 0], -np.expm1(-after / tau), rtol=0, atol=1e-12)
    assert np.all(lagged[:2] == 0.0)    # at rest under the first sample until the step


def test_ramp_lags_by_tau_in_steady_state():
    """Under T = r t the arm sees T(t - tau) once the start has died out: a lag of tau."""
    tau, rate = 0.8, 2.5
    stamps = np.arange(0.0, 60.0, 0.01)
    lagged = first_order_lag(tau, stamps, rate * stamps[:, None])[:, 0]
    late = stamps > 40 * tau          # the start's transient rate tau exp(-t / tau) < 1e-17
    np.testing.assert_allclose(lagged[late], rate * (stamps[late] - tau), rtol=1e-13)
    early = stamps[1:10]              # and before: r (t - tau (1 - exp(-t / tau)))
    np.testing.assert_allclose(lagged[1:10], rate * (early + tau * np.expm1(-early / tau)),
                               rtol=1e-12)


def test_independent_of_the_sample_rate():
    """100 Hz and 37 Hz samplings of one piecewise-linear signal: the same T_arm, 1e-12."""
    knots_t = np.arange(0.0, 21.0)
    rng = np.random.default_rng(4)
    knots_v = rng.uniform(0.0, 9.0, (2, knots_t.size))
    out = []
    for rate in (100, 37):
        stamps = np.arange(0, 20 * rate + 1) / rate      # both hold every integer second
        lagged = first_order_lag(0.9, stamps, _piecewise_linear(stamps, knots_t, knots_v))
        out.append(lagged[::rate])
    assert out[0].shape == (21, 2)
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-12)
    # A lag that did depend on the step (forward Euler) would differ far beyond that.
    assert np.max(np.abs(out[0][1:] - knots_v.T[1:])) > 0.1


def test_cached_read_only_and_never_stale():
    """A repeat is served from the cache; changed contents are filtered again."""
    stamps = np.arange(0.0, 5.0, 0.01)
    series = np.stack([np.sin(stamps), np.cos(stamps)], axis=-1)
    first = first_order_lag(0.5, stamps, series)
    assert first_order_lag(0.5, stamps, series.copy()) is first
    assert not first.flags.writeable
    series[100:, 0] += 1.0
    again = first_order_lag(0.5, stamps, series)
    assert again is not first and np.all(again[101:, 0] > first[101:, 0])
    assert np.array_equal(again[:, 1], first[:, 1])


def _recording(truth, seed=2, noise=Noise(), levels=(0.3, 10.5, 5)):
    stamps, tensions = hold_profile(sweep_levels(*levels), hold_s=2.0, ramp_s=1.0)
    return simulate(truth, stamps, tensions, noise=noise, seed=seed,
                    description='SYNTHETIC test: viscoelastic_lag')


def test_tau_zero_is_todays_path_bit_for_bit():
    """tau_s = 0 predicts exactly what the model without the effect predicts."""
    recording = _recording(PAPER)
    zero = LAG.apply(PAPER.replace(mu=0.1), 0.0)
    assert effects.arm_history(zero, recording.tension_stamps, recording.tensions) is \
        recording.tensions
    a, b = predict(PAPER.replace(mu=0.1), recording), predict(zero, recording)
    for name in ('sensor', 'phi', 'tensions', 'directions', 'valid'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # The path is continuous there: a vanishing tau changes nothing measurable.
    tiny = predict(LAG.apply(PAPER.replace(mu=0.1), 1e-9), recording)
    np.testing.assert_allclose(tiny.sensor, a.sensor, rtol=0, atol=1e-9)


def test_simulate_then_predict_gives_the_tip_back():
    """The truth's own params predict the simulated tip to the noise; without the lag, not."""
    truth = LAG.apply(PAPER, 1.0)
    quiet = Noise(tension_n=0.0, tracker_m=0.0, tracker_rad=0.0, jitter_s=0.0)
    exact = _recording(truth, noise=quiet)
    assert _rms(predict(truth, exact).sensor - exact.tip) < 2e-6
    noisy = _recording(truth)
    with_lag = _rms(predict(truth, noisy).sensor - noisy.tip)
    assert with_lag == pytest.approx(Noise().tracker_m, rel=0.15)
    assert _rms(predict(PAPER, noisy).sensor - noisy.tip) > 4 * with_lag
    # The directions of friction still follow the measured tensions.
    assert np.array_equal(predict(truth, noisy).directions, predict(PAPER, noisy).directions)


def test_discovery_recovers_tau():
    """discover, told to consider the lag, claims it and recovers tau within 30 %."""
    truth = LAG.apply(PAPER, 1.0)
    recording = _recording(truth, seed=5, levels=(0.3, 9.0, 4))
    found = discover(recording, PAPER, effects=['viscoelastic_lag'])
    assert [e.name for e in found.selected_effects] == ['viscoelastic_lag']
    tau = found.selected_effects[0].parameters['tau_s']
    assert tau == pytest.approx(1.0, rel=0.3)
    assert found.params.viscoelastic_tau == tau


def test_simulate_command_planar_and_three_tendons(tmp_path, capsys):
    """Simulate with --effect viscoelastic_lag=TAU, labelled; the help lists the effect."""
    with pytest.raises(SystemExit):
        main(['simulate', '--help'])
    assert 'viscoelastic_lag' in capsys.readouterr().out
    planar = str(tmp_path / 'planar')
    assert main(['simulate', '--out', planar, '--effect', 'viscoelastic_lag=0.7',
                 '--duration', '12', '--seed', '1']) == 0
    recording, _ = read_recording(planar)
    assert 'viscoelastic_lag=0.7' in recording.description
    assert recording.metadata['truth_effects'] == {'viscoelastic_lag': {'tau_s': 0.7}}
    lagged = LAG.apply(PAPER, 0.7)
    assert _rms(predict(lagged, recording).sensor - recording.tip) < \
        0.5 * _rms(predict(PAPER, recording).sensor - recording.tip)
    spatial = str(tmp_path / 'spatial')
    params = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
    assert main(['simulate', '--out', spatial, '--params', params, '--profile', 'controller',
                 '--effect', 'viscoelastic_lag=0.7', '--duration', '6', '--seed', '1']) == 0
    arm = LAG.apply(load_params(params), 0.7)
    recording, _ = read_recording(spatial, tendon_names=arm.tendon_names)
    assert 'viscoelastic_lag=0.7' in recording.description
    residual = predict(arm, recording).sensor - recording.tip
    assert np.sqrt(np.nanmean(np.sum(residual ** 2, axis=1) / 3)) < 1.3 * Noise().tracker_m


def test_a_small_delay_and_a_lag_of_the_same_time_are_named_alike():
    """
    1 / (1 + i w tau) ~ exp(-i w tau): on a smooth trajectory a 50 ms delay fits as a lag.

    Whichever is selected, the verdict names the other as indistinguishable (the paired
    z favours the lag, which also smooths the measured tension noise: no physics).
    """
    from softarm_model.analysis.simulate import controller_profile
    stamps, tensions = controller_profile(40.0, low=1.0, high=8.0, seed=4)
    truth = EFFECTS['time_offset'].apply(ArmParams(), 0.05)
    recording = simulate(truth, stamps, tensions, seed=4, description='SYNTHETIC delay')
    result = discover(recording, ArmParams(), effects=['time_offset', 'viscoelastic_lag'],
                      max_effects=1)
    selected = [e.name for e in result.selected_effects]
    assert selected in (['time_offset'], ['viscoelastic_lag'])
    value = list(result.selected_effects[0].parameters.values())[0]
    assert value == pytest.approx(0.05, rel=0.15)
    alike = result.judgement.indistinguishable
    other = {'time_offset', 'viscoelastic_lag'} - set(selected)
    assert alike is not None and [a['effects'] for a in alike['alternatives']] == [list(other)]
