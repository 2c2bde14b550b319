"""Issue 22: tracker outliers are judged in time on the measured pose, not against the model."""
import os

import numpy as np
import pytest

from softarm_model.analysis import robust
from softarm_model.analysis.recording import predict
from softarm_model.analysis.simulate import add_faults, controller_profile, creep, Faults, \
    simulate, staircase
from softarm_model.bag import read_recording
from softarm_model.cli import main
from softarm_model.model import ArmParams, EFFECTS, load_params
from softarm_model.model.effects import arm_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
THREE = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
LIMIT = 0.005                  # the issue: at most 0.5 % of a clean recording rejected
MISFIT_M = 0.00075            # a model misfit above the 0.5 mm tracker noise (per-axis rms)
PLANAR_STEPS = [[1, 0], [6, 0], [2, 0], [9, 0], [3, 0], [8, 0], [1, 0], [7, 0]]
THREE_STEPS = [[1, 1, 1], [6, 1, 1], [1, 5, 1], [2, 2, 7], [8, 1, 1], [1, 1, 1], [1, 8, 2]]


def lag(tau_s):
    """Make a ``tip_disturbance``: the arm's shape lags its tensions (first order, tau_s)."""
    def disturbance(stamps, arm, result):
        shape = result.sensor
        lagged, state, previous = np.empty_like(shape), shape[0].copy(), stamps[0]
        for i, (t, target) in enumerate(zip(stamps, shape)):
            state += (1.0 - np.exp(-(t - previous) / tau_s)) * (target - state)
            lagged[i], previous = state, t
        return lagged - shape
    return disturbance


def model_rule(stamps, residual, window_s=0.5):
    """Reproduce the rule this issue replaced: the model residual minus its running median."""
    dt = float(np.median(np.diff(stamps)))
    half = max(1, int(round(window_s / dt / 2)))
    padded = np.pad(residual, ((half, half), (0, 0)), mode='edge')
    smooth = np.median(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1, axis=0),
                       axis=-1)
    return robust.outlier_mask(residual - smooth)


def record(params, profile, effect=None, disturbance=None, seed=0):
    """Simulate ``params`` with ``effect`` (name, value) and a disturbance maker on."""
    truth = EFFECTS[effect[0]].apply(params, effect[1]) if effect else params
    return simulate(truth, *profile, seed=seed,
                    tip_disturbance=disturbance(truth) if disturbance else None)


def judged(recording, params):
    """Return (screen, residual) of ``recording`` against the nominal model ``params``."""
    residual = recording.tip - predict(params, recording).sensor
    return robust.screen(recording.tracker_stamps, recording.tip, recording.tip_phi,
                         residual, check=False), residual


def cli_recording(tmp_path, name, params, *args):
    """Run ``softarm simulate`` into ``tmp_path``/``name``; return the recording read back."""
    out = str(tmp_path / name)
    assert main(['simulate', '--out', out, '--quiet', *args]) == 0
    return read_recording(out, tendon_names=arm_params(params).tendon_names)[0]


PLANAR_CASES = {
    'controller, tip payload': (controller_profile(40.0, 1.0, 8.0), ('tip_payload', 0.05),
                                None),
    'controller, tendon friction': (controller_profile(40.0, 1.0, 8.0),
                                    ('tendon_friction', 0.1), None),
    'controller, creep (outside)': (controller_profile(40.0, 1.0, 8.0), None,
                                    lambda truth: creep(truth, 0.1, 1.0)),
    'steps 0.1 s ramps, friction': (staircase(PLANAR_STEPS, 2.0, 0.1),
                                    ('tendon_friction', 0.1), None),
    'steps 0.1 s ramps, lag 1 s (outside)': (staircase(PLANAR_STEPS, 2.0, 0.1), None,
                                             lambda truth: lag(1.0)),
}


@pytest.mark.parametrize('case', sorted(PLANAR_CASES))
def test_planar_clean_recording_with_model_misfit_keeps_its_samples(case):
    """The model misfits by an effect it lacks; no clean sample is taken for a spike."""
    profile, effect, disturbance = PLANAR_CASES[case]
    params = ArmParams()
    for seed in (0, 1):
        screen, residual = judged(record(params, profile, effect, disturbance, seed), params)
        # The misfit is real: above the 0.5 mm tracker noise on some axis.
        assert np.sqrt(np.mean(residual ** 2, axis=0)).max() > MISFIT_M
        assert screen.screened and np.mean(screen.outlier) <= LIMIT


def test_lag_staircase_defeats_the_model_rule_not_the_time_rule():
    """A 1 s shape lag on a fast staircase: the residual rule drops its samples, ours none."""
    params = ArmParams()
    rec = record(params, staircase(PLANAR_STEPS, 2.0, 0.1), disturbance=lambda t: lag(1.0))
    screen, residual = judged(rec, params)
    assert np.mean(model_rule(rec.tracker_stamps, residual)) > 0.03
    assert np.mean(screen.outlier) <= LIMIT


def test_three_tendon_controller_recordings_keep_their_samples(tmp_path):
    """i_support_3t, --profile controller, catalog effects the nominal model lacks."""
    params = load_params(THREE)
    for effect in ('tip_payload=0.05', 'tendon_friction=0.1'):
        rec = cli_recording(tmp_path, effect.split('=')[0], params, '--params', THREE, '--profile',
                            'controller', '--duration', '40', '--effect', effect)
        screen, residual = judged(rec, params)
        assert np.sqrt(np.mean(residual ** 2, axis=0)).max() > MISFIT_M
        assert screen.screened and np.mean(screen.outlier) <= LIMIT


@pytest.mark.parametrize('disturbance', ['lag', 'friction'])
def test_three_tendon_fast_staircase_keeps_its_samples(disturbance):
    """Tendons switching in 0.1 s ramps (the hard case for a time rule), 3-D arm."""
    params = load_params(THREE)
    profile = staircase(THREE_STEPS, 2.0, 0.1)
    for seed in (0, 1):
        if disturbance == 'lag':
            rec = record(params, profile, disturbance=lambda t: lag(1.0), seed=seed)
        else:
            rec = record(params, profile, ('tendon_friction', 0.1), seed=seed)
        screen, _ = judged(rec, params)
        assert np.mean(screen.outlier) <= LIMIT


def test_injected_spikes_are_found(tmp_path):
    """--outliers 0.01 (5-30 mm): at least 95 % found, at most 0.5 % false positives."""
    found = injected = false = clean = 0
    runs = [('planar', ArmParams(), []), ('three', load_params(THREE), ['--params', THREE])]
    for name, params, extra in runs:
        for effect in ('tip_payload=0.05', 'tendon_friction=0.1'):
            args = [*extra, '--profile', 'controller', '--duration', '40', '--effect', effect]
            truth = cli_recording(tmp_path, f'{name}{effect}', params, *args)
            faulty = cli_recording(tmp_path, f'{name}{effect}f', params, *args,
                                   '--outliers', '0.01')
            spike = np.any(faulty.tip != truth.tip, axis=1)
            assert faulty.metadata['faults']['outliers'] == np.count_nonzero(spike) > 0
            outlier = judged(faulty, params)[0].outlier
            found += np.count_nonzero(outlier & spike)
            injected += np.count_nonzero(spike)
            false += np.count_nonzero(outlier & ~spike)
            clean += np.count_nonzero(~spike)
    assert injected > 80
    assert found >= 0.95 * injected and false <= LIMIT * clean


def test_spikes_at_step_edges_and_on_fast_ramps_are_caught():
    """8 mm spikes at a ramp's corners (across the motion) and middle; clusters of 2 and 3."""
    params = ArmParams()
    rec = record(params, staircase(PLANAR_STEPS, 2.0, 0.1), ('tendon_friction', 0.1))
    stamps, tip = rec.tracker_stamps, rec.tip.copy()
    velocity = np.gradient(tip[:, :2], stamps, axis=0)
    speed = np.linalg.norm(velocity, axis=1)
    assert robust.screen(stamps, tip, rec.tip_phi, tip, check=False).outlier.sum() == 0
    # Each ramp: the last sample before it and the first after it (in-plane, across the
    # motion), its middle (out of plane); the hold after it a cluster of 2 or 3 equal spikes.
    starts = np.flatnonzero((speed[1:] > 0.2) & (speed[:-1] <= 0.2)) + 1
    hit = []
    for k, first in enumerate(starts):
        ramp = first + np.flatnonzero(speed[first:first + 15] > 0.2)
        across = velocity[ramp[len(ramp) // 2]][::-1] * [1, -1]
        direction = np.append(across / np.linalg.norm(across), 0.0)
        for i in (first - 1, ramp[-1] + 1):
            tip[i] += 0.008 * direction
        tip[ramp[len(ramp) // 2], 2] += 0.008         # mid-ramp: off the plane of motion
        hit.extend([first - 1, ramp[len(ramp) // 2], ramp[-1] + 1])
        cluster = np.arange(first + 40, first + 42 + k % 2)
        tip[cluster] += 0.008 * direction
        hit.extend(cluster)
    assert len(starts) >= 6
    outlier = robust.screen(stamps, tip, rec.tip_phi, tip, check=False).outlier
    assert not np.any(np.delete(outlier, hit))
    assert np.count_nonzero(outlier[hit]) >= 0.9 * len(hit)
    assert all(outlier[cluster]) and outlier[hit[1]]


def test_decision_does_not_depend_on_the_model():
    """The same mask for two different residuals; not predicted: not judged, still a neighbour."""
    params = ArmParams()
    rec = add_faults(record(params, controller_profile(30.0, 1.0, 8.0),
                            ('tip_payload', 0.05)), Faults(outliers=0.02), seed=3)
    args = rec.tracker_stamps, rec.tip, rec.tip_phi
    nominal = robust.screen(*args, rec.tip - predict(params, rec).sensor, check=False)
    other = robust.screen(*args, np.random.default_rng(1).normal(0, 0.05, rec.tip.shape),
                          check=False)
    assert nominal.outlier.sum() > 10
    assert np.array_equal(nominal.outlier, other.outlier)
    assert np.array_equal(nominal.scale_m, other.scale_m)
    unpredicted = np.zeros(rec.tip.shape)
    unpredicted[np.flatnonzero(nominal.outlier)[:3]] = np.nan
    partial = robust.screen(*args, unpredicted, check=False)
    assert np.count_nonzero(nominal.outlier & ~partial.outlier) == 3


def test_static_hold_dropout_duplicates_sparse_and_angle():
    """A hold's spikes, one right after a dropout, duplicates, the angle; sparse data alone."""
    rng = np.random.default_rng(4)
    stamps = np.arange(0.0, 20.0, 0.02)
    tip = np.array([0.15, 0.02, 0.0]) + rng.normal(0.0, 5e-4, (stamps.size, 3))
    phi = 0.3 + rng.normal(0.0, 0.003, stamps.size)
    keep = (stamps < 8.0) | (stamps > 10.0)          # a 2 s dropout
    stamps, tip, phi = stamps[keep], tip[keep], phi[keep]
    after = int(np.flatnonzero(stamps > 10.0)[0])
    spikes = [50, 51, 300, after, after + 200]
    tip[spikes] += [0.006, -0.004, 0.003]
    phi[700] += 0.05                                  # a spike of the angle alone
    stamps, tip, phi = (np.insert(a, 120, a[120], axis=0) for a in (stamps, tip, phi))
    spikes = [s + (s >= 120) for s in spikes] + [701]
    screen = robust.screen(stamps, tip, phi, np.zeros(tip.shape))
    assert np.flatnonzero(screen.outlier).tolist() == spikes
    assert np.flatnonzero(screen.duplicate).tolist() == [121]
    assert [round(d['length_s'], 2) for d in screen.dropouts] == [2.04]
    assert screen.scale_m == pytest.approx([5e-4] * 3, rel=0.25)
    assert 0.002 < screen.summary()['scale_rad'] < 0.005
    # Without an angle (NaN) the angle spike is not seen; the positions' spikes still are.
    blind = robust.screen(stamps, tip, np.full(stamps.size, np.nan), np.zeros(tip.shape))
    assert np.flatnonzero(blind.outlier).tolist() == spikes[:-1]
    assert blind.summary()['scale_rad'] is None
    sparse = robust.screen(np.arange(8.0) * 10, tip[:8], phi[:8], np.zeros((8, 3)))
    assert not sparse.screened and not sparse.outlier.any()
