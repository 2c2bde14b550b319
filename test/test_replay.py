"""softarm replay: the report, its numbers on clean, biased and measured data, its outputs."""
import json
import os

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from softarm_model.analysis import replay as stats
from softarm_model.analysis.recording import Recording
from softarm_model.analysis.simulate import hold_profile, Noise, simulate, sweep_levels
from softarm_model.bag import read_recording, write_recording
from softarm_model.cli import main
from softarm_model.model import ArmParams, save_params, solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
START = 1767225600.0
NOISE = Noise()


def _replay(bag, out, *extra):
    code = main(['replay', str(bag), '--out', str(out), *extra])
    with open(os.path.join(str(out), 'replay.json'), encoding='utf-8') as stream:
        return code, json.load(stream)


@pytest.fixture(scope='module')
def clean_bag(tmp_path_factory):
    """About 25 s of a SYNTHETIC sweep without effects, 4 markers."""
    stamps, tensions = hold_profile(sweep_levels(0.5, 9.0, 4), hold_s=3.0, ramp_s=1.0)
    recording = simulate(ArmParams(), stamps, tensions, noise=NOISE, seed=11,
                         start_time=START, markers=4, description='clean sweep')
    return write_recording(recording, str(tmp_path_factory.mktemp('clean') / 'clean'),
                           compression='zstd')


def test_report_keys_and_noise_level(clean_bag, tmp_path):
    """replay.json has CONTRACT.md's keys; on clean data the error is the tracker noise."""
    code, report = _replay(clean_bag, tmp_path, '--no-plots')
    assert code == 0
    for key in ('tip_error_m', 'samples', 'messages', 'holds'):
        assert key in report
    assert set(report['tip_error_m']) >= {'mean', 'rms', 'p95', 'max'}
    msgs = report['messages']
    assert msgs['used'] + sum(msgs['rejected'].values()) == msgs['read']
    recording, _ = read_recording(clean_bag)
    assert msgs['read'] == recording.tension_stamps.size + 2 * recording.tracker_stamps.size
    assert report['synthetic'] is True and 'SYNTHETIC' in report['data_label']
    # 3-D tracker noise of sigma per axis: RMS distance sqrt(3) sigma.
    expected = np.sqrt(3) * NOISE.tracker_m
    rms = report['tip_error_m']['rms']
    assert 0.5 * expected < rms < 2.0 * expected
    tip = report['tip_error_m']
    assert tip['mean'] <= tip['rms'] <= tip['max'] and tip['p95'] <= tip['max']
    assert report['tip_error_mm']['rms'] == pytest.approx(rms * 1e3)
    assert report['tip_error_percent_length']['rms'] == pytest.approx(rms / 0.15 * 100)
    # Orientation: tracker angle noise, in degrees.
    assert report['orientation_error_deg']['rms'] < 3 * np.degrees(NOISE.tracker_rad)
    # The markers see the same noise along the whole arm (each marker at its arc position).
    per_marker = np.array(report['shape']['per_marker_rms_m'])
    assert np.all((0.5 * expected < per_marker) & (per_marker < 2.0 * expected))
    # The hold table: one row per level, measured and predicted tips agree to noise.
    assert len(report['holds']) == 7
    assert [row['direction'] for row in report['holds']] == ['loading'] * 4 + ['unloading'] * 3
    np.testing.assert_allclose([row['tension_n'][0] for row in report['holds']],
                               sweep_levels(0.5, 9.0, 4), atol=0.02)
    assert max(row['error_m'] for row in report['holds']) < expected


def test_table1_reproduces_the_reference_error(tmp_path):
    """bags/table1 (the paper's measured points): max 9.1 mm, mean 4.4 mm (MODEL.md)."""
    code, report = _replay(os.path.join(ROOT, 'bags', 'table1'), tmp_path, '--no-plots')
    assert code == 0 and report['synthetic'] is False
    assert report['samples'] == 8
    assert report['tip_error_mm']['max'] == pytest.approx(9.1, abs=0.1)
    assert report['tip_error_mm']['mean'] == pytest.approx(4.4, abs=0.1)
    assert report['orientation_error_deg']['rms'] is None     # not measured
    rows = report['holds']
    assert [row['tension_n'][0] for row in rows] == \
        pytest.approx([2.73, 3.47, 6.69, 6.94, 7.43, 7.93, 9.66, 10.90])
    # Row by row against MODEL.md's independent reference tips (RK4, 400 steps).
    reference = [(0.144510, 0.028279), (0.142263, 0.034685), (0.131569, 0.057294),
                 (0.130707, 0.058737), (0.129008, 0.061451), (0.127262, 0.064073),
                 (0.121169, 0.072094), (0.116803, 0.076958)]
    predicted = [(row['predicted']['x'], row['predicted']['y']) for row in rows]
    np.testing.assert_allclose(predicted, reference, atol=2e-6)


def test_friction_shows_as_hysteresis_and_the_right_mu_removes_it(tmp_path):
    """Unloading holds sit beyond the frictionless prediction, loading ones short of it."""
    stamps, tensions = hold_profile(sweep_levels(1.0, 9.0, 4), hold_s=2.0, ramp_s=1.0)
    truth = ArmParams(mu=0.1)
    bag = write_recording(simulate(truth, stamps, tensions, seed=5, start_time=START),
                          str(tmp_path / 'friction'))
    _, plain = _replay(bag, tmp_path / 'plain', '--no-plots')
    offsets = {'loading': [], 'unloading': []}
    for row in plain['holds'][1:-1]:
        offsets[row['direction']].append(row['measured']['y'] - row['predicted']['y'])
    # Hold means carry ~0.07 mm of noise; friction moves them by 0.4-1.5 mm here.
    assert max(offsets['loading']) < -3e-4 and min(offsets['unloading']) > 3e-4
    params = tmp_path / 'mu.yaml'
    save_params(truth, str(params))
    _, fitted = _replay(bag, tmp_path / 'fitted', '--no-plots', '--params', str(params))
    assert fitted['effects'] == {'tendon_friction': 0.1}
    noise = np.sqrt(3) * NOISE.tracker_m
    assert plain['tip_error_m']['rms'] > 1.3 * noise
    assert fitted['tip_error_m']['rms'] < 1.2 * noise
    assert max(row['error_m'] for row in fitted['holds']) < 0.4e-3


def test_predictions_bag_and_plots(clean_bag, tmp_path):
    """DIR/predictions holds the inputs plus shape, tip and the tip error, consistently."""
    code, report = _replay(clean_bag, tmp_path)
    assert code == 0
    assert sorted(os.path.basename(p) for p in report['outputs']['plots']) == \
        ['tip_error_tension.png', 'tip_error_time.png', 'tip_trajectory.png']
    assert all(os.path.getsize(p) > 10000 for p in report['outputs']['plots'])
    store = get_typestore(Stores.ROS2_JAZZY)
    topics = {}
    with Reader(str(tmp_path / 'predictions')) as reader:
        for conn, _, raw in reader.messages():
            topics.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
    assert set(topics) == {'/softarm/tendon_tensions', '/tracker/tip_pose', '/tracker/markers',
                           '/softarm/shape', '/softarm/tip_pose', '/softarm/tip_error'}
    n = report['samples']
    assert len(topics['/softarm/shape']) == len(topics['/softarm/tip_error']) == n
    tips = np.array([[m.pose.position.x, m.pose.position.y] for m in topics['/softarm/tip_pose']])
    ends = np.array([[m.poses[-1].pose.position.x, m.poses[-1].pose.position.y]
                     for m in topics['/softarm/shape']])
    np.testing.assert_array_equal(tips, ends)
    measured = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                         for m in topics['/tracker/tip_pose']])
    error = np.array([m.data for m in topics['/softarm/tip_error']])
    recomputed = np.linalg.norm(measured - np.column_stack([tips, np.zeros(n)]), axis=1)
    np.testing.assert_allclose(error, recomputed, rtol=0, atol=1e-12)
    assert np.sqrt(np.mean(error ** 2)) == pytest.approx(report['tip_error_m']['rms'])
    assert all(m.header.frame_id == 'softarm_base' for m in topics['/softarm/shape'])


def test_samples_outside_tension_coverage_are_counted(tmp_path):
    """Tracker poses before the first or after the last tension are rejected by reason."""
    stamps, tensions = hold_profile([2.0, 5.0], hold_s=1.0, ramp_s=0.5)
    rec = simulate(ArmParams(), stamps, tensions, seed=2, start_time=START)
    keep = (rec.tension_stamps > rec.tension_stamps[0] + 0.3) & \
        (rec.tension_stamps < rec.tension_stamps[-1] - 0.2)
    cut = Recording(rec.tension_stamps[keep], rec.tensions[keep], rec.tracker_stamps,
                    rec.tip, rec.tip_phi, synthetic=True)
    outside = int(np.count_nonzero((rec.tracker_stamps < cut.tension_stamps[0]) |
                                   (rec.tracker_stamps > cut.tension_stamps[-1])))
    assert outside > 10
    _, report = _replay(write_recording(cut, str(tmp_path / 'cut')), tmp_path / 'o',
                        '--no-plots')
    msgs = report['messages']
    assert msgs['rejected'] == {'outside_tension_coverage': outside}
    assert msgs['used'] + outside == msgs['read']
    assert report['samples'] == rec.tracker_stamps.size - outside
    part = msgs['topics']['/tracker/tip_pose']
    assert part['used'] + sum(part['rejected'].values()) == part['read']


def test_cli_errors_are_clear(tmp_path, clean_bag, capsys):
    """Bad bags give one line on stderr and exit 1; --salvage replays the readable part."""
    assert main(['replay', str(tmp_path / 'absent'), '--out', str(tmp_path / 'o')]) == 1
    assert 'no bag at' in capsys.readouterr().err
    data = os.path.join(clean_bag, 'clean_0.mcap')
    cut = tmp_path / 'cut.mcap'
    with open(data, 'rb') as stream:
        cut.write_bytes(stream.read()[:os.path.getsize(data) * 2 // 3])
    assert main(['replay', str(cut), '--out', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err
    assert 'softarm replay: error:' in err and 'truncated' in err and 'Traceback' not in err
    code, report = _replay(cut, tmp_path / 's', '--salvage', '--no-plots')
    assert code == 0 and report['samples'] > 100
    assert report['messages']['damage'][0]['readable_bytes'] > 0


def test_statistics_helpers():
    """Error statistics, angle wrapping, interpolation along X and the account."""
    s = stats.error_stats([3.0, 4.0, np.nan, 0.0, 5.0])
    assert s['mean'] == 3.0 and s['max'] == 5.0 and s['rms'] == pytest.approx(np.sqrt(12.5))
    assert stats.error_stats([])['rms'] is None
    assert stats.angle_errors(np.pi - 0.01, -np.pi + 0.01) == pytest.approx(0.02)
    result = solve(ArmParams(), [[6.0, 0.0], [0.0, 3.0]])
    at_nodes = stats.points_along(result, result.X)
    np.testing.assert_allclose(at_nodes[..., 0], result.x, atol=1e-15)
    np.testing.assert_allclose(at_nodes[..., 1], result.y, atol=1e-15)
    assert at_nodes.shape == (2, ArmParams().nodes, 3) and not at_nodes[..., 2].any()
    fine = solve(ArmParams(nodes=801), [6.0, 0.0])
    between = stats.points_along(result, [0.0375, 0.1234])[0, :, :2]
    np.testing.assert_allclose(between, fine.points_at([0.0375, 0.1234]), atol=1e-7)
    np.testing.assert_allclose(stats.marker_arc_positions(0.15, 3), [0.05, 0.1, 0.15])
    account = {'read': 10, 'used': 10, 'rejected': {}, 'topics': {
        't': {'read': 6, 'used': 6, 'rejected': {}}}}
    done = stats.complete_account(account, 't', np.array([1, 1, 0, 1, 1, 1], bool),
                                  np.array([1, 0, 0, 1, 1, 1], bool))
    assert done['rejected'] == {'outside_tension_coverage': 1, 'solver_failed': 1}
    assert done['used'] == 8 and done['topics']['t']['used'] == 4
    assert account['used'] == 10       # the input is left alone


def test_markers_on_their_own_stamps(tmp_path):
    """Markers stamped apart from the tip poses are predicted at their own stamps."""
    stamps, tensions = hold_profile([2.0, 7.0], hold_s=1.5, ramp_s=1.0)
    rec = simulate(ArmParams(), stamps, tensions, seed=8, start_time=START, markers=3)
    every_other = slice(0, None, 2)
    split = Recording(rec.tension_stamps, rec.tensions, rec.tracker_stamps[1::2],
                      rec.tip[1::2], rec.tip_phi[1::2], rec.marker_stamps[every_other],
                      rec.markers[every_other], synthetic=True, metadata=rec.metadata)
    _, report = _replay(write_recording(split, str(tmp_path / 'split')), tmp_path / 'o',
                        '--no-plots')
    assert report['shape']['samples'] == split.marker_stamps.size
    assert report['shape']['marker_arc_positions_m'] == rec.metadata['marker_arc_positions']
    per_marker = np.array(report['shape']['per_marker_rms_m'])
    expected = np.sqrt(3) * NOISE.tracker_m
    assert np.all((0.5 * expected < per_marker) & (per_marker < 2.0 * expected))
    msgs = report['messages']
    assert msgs['used'] + sum(msgs['rejected'].values()) == msgs['read']


def test_through_node_agrees_with_offline(tmp_path):
    """A running shape_node, fed the bag's tensions, answers as the offline solve (1e-9 m)."""
    stamps, tensions = hold_profile([2.0, 8.0, 4.0], hold_s=0.4, ramp_s=0.4)
    truth = ArmParams(mu=0.1)     # friction: the node must infer directions as replay does
    bag = write_recording(simulate(truth, stamps, tensions, seed=6, start_time=START),
                          str(tmp_path / 'live'))
    params = tmp_path / 'mu.yaml'
    save_params(truth, str(params))
    code, report = _replay(bag, tmp_path / 'o', '--no-plots', '--through-node', '--params',
                           str(params))
    node = report['through_node']
    recording, _ = read_recording(bag)
    assert code == 0 and node['agrees'] is True
    assert node['published'] == node['answered'] == recording.tension_stamps.size
    assert node['max_difference_m'] <= 1e-9
    assert 80 <= node['domain_id'] <= 99
    # What the node published is recorded, stamped as the inputs it answers.
    with Reader(node['node_bag']) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {'/softarm/tendon_tensions': node['published'],
                      '/softarm/tip_pose': node['answered'], '/softarm/shape': node['answered']}
