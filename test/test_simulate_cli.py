"""softarm simulate: a labelled SYNTHETIC bag of the true arm, effects and clock faults."""
import os

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from softarm_model.analysis.recording import predict
from softarm_model.bag import read_recording
from softarm_model.bag.recording_io import SYNTHETIC_LABEL
from softarm_model.cli import main
from softarm_model.model import ArmParams


def _simulate(tmp_path, name, *args):
    out = str(tmp_path / name)
    assert main(['simulate', '--out', out, *args]) == 0
    return out


def test_simulate_writes_a_labelled_bag_of_the_true_arm(tmp_path):
    """Effects switched on in the truth: the bag says SYNTHETIC and what the truth was."""
    bag = _simulate(tmp_path, 'sim', '--effect', 'tendon_friction=0.1', '--effect',
                    'tip_payload=0.03', '--duration', '24', '--markers', '3', '--seed', '3',
                    '--tracker-noise', '0.0002')
    recording, account = read_recording(bag)
    assert recording.synthetic and 'SYNTHETIC' in recording.description
    assert 'tendon_friction=0.1' in recording.description
    custom = recording.metadata['custom_data']
    assert custom['softarm.synthetic'] == 'true' and custom['softarm.label'] == SYNTHETIC_LABEL
    assert recording.metadata['truth_effects'] == {'tendon_friction': {'mu': 0.1},
                                                   'tip_payload': {'mass_kg': 0.03}}
    with Reader(bag) as reader:       # what another tool sees
        assert reader.storage.metadata.custom['softarm.synthetic'] == 'true'
    # Rates and duration as asked: 100 Hz tensions, 50 Hz tracker, 24 s.
    assert np.median(np.diff(recording.tension_stamps)) == pytest.approx(0.01, abs=1e-3)
    assert np.median(np.diff(recording.tracker_stamps)) == pytest.approx(0.02, abs=1e-3)
    assert recording.tension_stamps[-1] - recording.tension_stamps[0] == \
        pytest.approx(24.0, abs=0.05)
    assert recording.markers.shape == (recording.tracker_stamps.size, 3, 3)
    # The tracker shows the true arm: predicting with the truth leaves only the noise (the
    # true arm's friction flips at the turning points, as offline predictions date them).
    truth = ArmParams(mu=0.1, payload_mass=0.03)
    for params, low, high in ((truth, 0.5, 1.6), (ArmParams(), 3.0, np.inf)):
        error = np.linalg.norm(predict(params, recording, lag_free=True).sensor -
                               recording.tip, axis=1)
        rms = np.sqrt(np.nanmean(error ** 2)) / (np.sqrt(3) * 0.0002)
        assert low < rms < high


def test_same_seed_same_bytes_and_profiles(tmp_path):
    """Reproducible output; steps, ramps and a second tendon follow the options."""
    (tmp_path / 'one').mkdir()
    (tmp_path / 'two').mkdir()
    a = _simulate(tmp_path, 'one/sim', '--profile', 'steps', '--levels', '2,6', '--hold', '1',
                  '--ramp', '0.5', '--second', 'constant', '--t2', '1.5', '--seed', '9')
    b = _simulate(tmp_path, 'two/sim', '--profile', 'steps', '--levels', '2,6', '--hold', '1',
                  '--ramp', '0.5', '--second', 'constant', '--t2', '1.5', '--seed', '9')
    for name in ('sim_0.mcap', 'metadata.yaml'):
        with open(os.path.join(a, name), 'rb') as fa, open(os.path.join(b, name), 'rb') as fb:
            assert fa.read() == fb.read()
    recording, _ = read_recording(a)
    assert np.mean(recording.tensions[:, 1]) == pytest.approx(1.5, abs=0.01)
    assert recording.tensions[:50, 0].mean() == pytest.approx(2.0, abs=0.02)
    ramp = _simulate(tmp_path, 'ramp', '--profile', 'ramp', '--low', '1', '--high', '5',
                     '--ramp', '2', '--second', 'mirror', '--jitter', '0',
                     '--tension-noise', '0')
    recording, _ = read_recording(ramp)
    # Mirror, an antagonist: T1 + T2 = 1 + 5 N throughout, T1 rises to 5 N and back.
    np.testing.assert_allclose(recording.tensions.sum(axis=1), 6.0, atol=1e-9)
    assert recording.tensions[0, 0] == pytest.approx(1.0, abs=1e-9)
    assert recording.tensions[:, 0].max() == pytest.approx(5.0, abs=0.05)


def test_bad_options(tmp_path, capsys):
    """Unknown effects and impossible profiles are refused with a clear message."""
    with pytest.raises(SystemExit):
        main(['simulate', '--out', str(tmp_path / 'x'), '--effect', 'magic=1'])
    assert 'tendon_friction' in capsys.readouterr().err
    assert main(['simulate', '--out', str(tmp_path / 'x'), '--profile', 'steps',
                 '--levels', '2,-1']) == 1
    assert 'tendon cannot push' in capsys.readouterr().err
    assert main(['simulate', '--out', str(tmp_path / 'x'), '--effect',
                 'tendon_friction=7']) == 1
    assert 'mu must lie in' in capsys.readouterr().err
