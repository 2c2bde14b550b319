"""Controller data (issue 13): two active tendons, smooth trajectories, tracker faults."""
import numpy as np
import pytest

from softarm_model.analysis.simulate import add_faults, antagonistic_profile, \
    controller_profile, Faults, Noise, simulate
from softarm_model.bag import read_recording
from softarm_model.cli import main
from softarm_model.model import ArmParams
from softarm_model.model.directions import infer_directions


def _simulate(tmp_path, name, *args):
    out = str(tmp_path / name)
    assert main(['simulate', '--out', out, *args]) == 0
    return out


def test_profiles_bend_both_ways_with_both_tendons_active(tmp_path):
    """Antagonistic staircases and controller trajectories: pretension, both directions."""
    stamps, tensions = antagonistic_profile(high=6.0, pretension=1.5, steps=3)
    assert tensions.min() == pytest.approx(1.5)
    drive = tensions[:, 0] - tensions[:, 1]
    assert drive.max() == pytest.approx(4.5) and drive.min() == pytest.approx(-4.5)
    stamps, tensions = controller_profile(60.0, low=1.0, high=7.0, seed=4)
    assert tensions.min() == pytest.approx(1.0) and tensions.max() == pytest.approx(7.0)
    assert np.ptp(tensions[:, 0] - tensions[:, 1]) > 4.0
    # No holds: the fastest tendon moves on almost every 0.5 s stretch.
    speed = np.abs(np.gradient(tensions, stamps, axis=0)).max(axis=1)
    assert np.mean(speed < 0.05) < 0.05
    # Each tendon reverses its direction of motion every few seconds, on its own.
    dirs = infer_directions(tensions, 0.3)
    flips = np.count_nonzero(np.diff(dirs, axis=0), axis=0)
    assert np.all(flips >= 60.0 / 8.0) and np.all(flips <= 60.0 / 1.0)
    assert np.mean(dirs[:, 0] != dirs[:, 1]) > 0.2
    # The CLI writes it, labelled SYNTHETIC, at the rates asked.
    bag = _simulate(tmp_path, 'ctrl', '--profile', 'controller', '--duration', '20',
                    '--pretension', '0.8', '--high', '6', '--tracker-rate', '40')
    recording, account = read_recording(bag)
    assert recording.synthetic and 'SYNTHETIC' in recording.description
    assert recording.tensions.min() > 0.6 and account['rejected'] == {}
    assert np.median(np.diff(recording.tracker_stamps)) == pytest.approx(0.025, abs=1e-3)


def test_faults_are_what_was_asked():
    """Spikes of 5-30 mm on the asked fraction, dropouts of the asked length, duplicates."""
    stamps, tensions = controller_profile(80.0, seed=1)
    clean = simulate(ArmParams(), stamps, tensions, noise=Noise(tracker_m=0.0), seed=2)
    rec = add_faults(clean, Faults(outliers=0.02, dropout_s=3.0, duplicates=0.01), seed=2)
    info = rec.metadata['faults']
    assert len(info['dropouts']) == 2
    gaps = np.diff(rec.tracker_stamps)
    assert np.count_nonzero(gaps > 2.9) == 2 and gaps.max() < 3.1
    assert np.count_nonzero(gaps == 0) == info['duplicates']
    assert info['duplicates'] == pytest.approx(0.01 * rec.tracker_stamps.size, rel=0.4)
    # Every kept pose is the clean one or a spike of 5-30 mm.
    index = np.searchsorted(clean.tracker_stamps, rec.tracker_stamps)
    moved = np.linalg.norm(rec.tip - clean.tip[index], axis=1)
    spikes = moved[moved > 0]
    assert spikes.min() >= 0.005 and spikes.max() <= 0.03
    assert np.unique(rec.tracker_stamps[moved > 0]).size == \
        pytest.approx(0.02 * clean.tracker_stamps.size, rel=0.3)
