"""Issue 9: every tool fails cleanly and nothing is silently wrong (real MCAP files, real CLI)."""
import dataclasses
import json
import os
import re

import numpy as np
import pytest

from softarm_model.analysis import replay as stats
from softarm_model.analysis.recording import Recording
from softarm_model.analysis.simulate import hold_profile, Noise, simulate, sweep_levels
from softarm_model.bag import cdr
from softarm_model.bag import read_recording, recording_topics, Topic, write_bag, \
    write_recording
from softarm_model.bag.recording_io import TENSIONS, TRACKER
from softarm_model.cli import main
from softarm_model.commands.common import CommandError
from softarm_model.commands.outputs import OutputDir
from softarm_model.model import ArmParams

START = 1767225600.0


@pytest.fixture(scope='module')
def recording():
    """About 20 s of a SYNTHETIC sweep (tensions 0.5-9 N at 100 Hz, tracker at 50 Hz)."""
    stamps, tensions = hold_profile(sweep_levels(0.5, 9.0, 3), hold_s=3.0, ramp_s=1.0)
    return simulate(ArmParams(), stamps, tensions, noise=Noise(), seed=3, start_time=START,
                    description='reliability')


def _replay(bag, out, *extra, capsys=None):
    code = main(['replay', str(bag), '--out', str(out), '--no-plots', *extra])
    path = os.path.join(str(out), 'replay.json')
    report = None
    if code != 1 and os.path.exists(path):
        with open(path, encoding='utf-8') as stream:
            report = json.load(stream)
    return code, report


def _one_line_error(capsys, *words):
    err = capsys.readouterr().err.strip()
    assert 'Traceback' not in err
    last = err.splitlines()[-1]
    assert last.startswith('softarm ') and ': error: ' in last, err
    for word in words:
        assert word in last, last
    return last


def _with_tensions(recording, tensions, stamps=None):
    stamps = recording.tension_stamps if stamps is None else stamps
    return dataclasses.replace(recording, tensions=np.asarray(tensions, dtype=float),
                               tension_stamps=np.asarray(stamps, dtype=float))


def _joint(stamp_ns, names, efforts, frame=''):
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return cdr.encode('sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': sec, 'nanosec': nsec}, 'frame_id': frame},
        'name': list(names), 'position': [], 'velocity': [], 'effort': list(efforts)})


def _bag_with_tension_payloads(tmp_path, recording, payloads, name='bag'):
    tracker = recording_topics(recording)[1]
    times = [int(START * 1e9) + i for i in range(len(payloads))]
    topics = [Topic(TENSIONS, 'sensor_msgs/msg/JointState', times, payloads), tracker]
    return write_bag(str(tmp_path / name), topics)


# --- item 2: all of a topic's messages rejected ---------------------------------------

@pytest.mark.parametrize('fault', ['nan', 'unstamped', 'three_names', 'duplicate_names',
                                   'unknown_names'])
def test_all_tensions_rejected_is_a_clear_error(tmp_path, recording, capsys, fault):
    t0 = int(START * 1e9)
    good = ('tendon_1', 'tendon_2')
    make = {
        'nan': lambda i: _joint(t0 + i * 10 ** 7, good, [float('nan'), 0.0]),
        'unstamped': lambda i: _joint(0, good, [1.0, 0.0]),
        'three_names': lambda i: _joint(t0 + i * 10 ** 7, good + ('x',), [1.0, 0.0, 0.0]),
        'duplicate_names': lambda i: _joint(t0 + i * 10 ** 7, ('tendon_1',) * 2, [1.0, 0.0]),
        'unknown_names': lambda i: _joint(t0 + i * 10 ** 7, ('a', 'b'), [1.0, 0.0]),
    }[fault]
    bag = _bag_with_tension_payloads(tmp_path, recording, [make(i) for i in range(50)])
    if fault in ('three_names', 'unknown_names'):
        # Other tendons than the params': one line naming both lists (issue 22).
        with pytest.raises(ValueError, match=r"the bag's tensions name the tendons \["):
            read_recording(bag)
        code, _ = _replay(bag, tmp_path / 'out')
        assert code == 1
        _one_line_error(capsys, "the params ['tendon_1', 'tendon_2']")
        return
    _, account = read_recording(bag)                     # before: IndexError in finish
    assert account['topics'][TENSIONS]['used'] == 0
    assert account['topics'][TENSIONS]['read'] == 50
    assert sum(account['topics'][TENSIONS]['rejected'].values()) == 50
    code, _ = _replay(bag, tmp_path / 'out')
    assert code == 1
    _one_line_error(capsys, 'no usable tension or tracker messages')


def test_all_poses_in_the_wrong_frame_is_a_clear_error(tmp_path, recording, capsys):
    topics = recording_topics(recording)
    tracker = topics[1]
    payloads = [p.replace(b'softarm_base', b'world_frame_') for p in tracker.payloads]
    bag = write_bag(str(tmp_path / 'frame'), [topics[0], dataclasses.replace(
        tracker, payloads=payloads)])
    _, account = read_recording(bag)
    assert account['topics'][TRACKER]['rejected'] == {'wrong_frame': len(payloads)}
    assert main(['replay', bag, '--out', str(tmp_path / 'o'), '--no-plots']) == 1
    _one_line_error(capsys, 'no usable')


# --- item 4: tension gaps --------------------------------------------------------------

def test_tension_gap_rejects_the_poses_interpolated_over_it(tmp_path, recording):
    ts = recording.tension_stamps
    t0 = ts[0]
    keep = (ts < t0 + 5.0) | (ts > t0 + 12.0)             # a 7 s gap at 100 Hz
    gapped = _with_tensions(recording, recording.tensions[keep], ts[keep])
    bag = write_recording(gapped, str(tmp_path / 'gap'))
    code, report = _replay(bag, tmp_path / 'out')
    assert code == 0
    inside = (recording.tracker_stamps > ts[keep][ts[keep] < t0 + 5.0][-1]) & \
        (recording.tracker_stamps < ts[keep][ts[keep] > t0 + 12.0][0])
    assert report['messages']['rejected']['tension_gap'] == int(np.count_nonzero(inside))
    assert report['samples'] == recording.tracker_stamps.size - int(np.count_nonzero(inside))
    _, clean = _replay(write_recording(recording, str(tmp_path / 'clean')), tmp_path / 'c')
    # Without the gap poses the error is the tracker noise, as on the clean bag.
    assert report['tip_error_m']['rms'] < 1.3 * clean['tip_error_m']['rms']
    code, loose = _replay(bag, tmp_path / 'loose', '--max-tension-gap', '0')
    assert 'tension_gap' not in loose['messages']['rejected']
    assert loose['tip_error_m']['rms'] > 2 * clean['tip_error_m']['rms']


def test_tension_gaps_threshold_in_periods():
    ts = np.array([0.0, 0.01, 0.02, 0.03, 0.2, 0.21])     # period 0.01 s, one 0.17 s gap
    at = np.array([0.005, 0.03, 0.1, 0.2, 0.205, -1.0, 1.0])
    np.testing.assert_array_equal(stats.tension_gaps(ts, at, 5.0),
                                  [False, False, True, False, False, False, False])
    assert not stats.tension_gaps(ts, at, 20.0).any()
    assert not stats.tension_gaps(ts, at, 0.0).any()


# --- item 5: a negative header stamp ---------------------------------------------------

def test_negative_stamp_is_rejected_and_replay_goes_on(tmp_path, recording, capsys):
    topics = recording_topics(recording)
    tensions = topics[0]
    payloads = list(tensions.payloads)
    payloads[10] = _joint(-5 * 10 ** 9, ('tendon_1', 'tendon_2'), [1.0, 0.0])
    bag = write_bag(str(tmp_path / 'neg'), [dataclasses.replace(tensions, payloads=payloads),
                                            topics[1]])
    for extra in ((), ('--salvage',)):
        code, report = _replay(bag, tmp_path / f'out{len(extra)}', *extra)
        assert code == 0
        assert report['messages']['rejected']['invalid_stamp'] == 1
        assert os.path.isfile(tmp_path / f'out{len(extra)}' / 'predictions' / 'metadata.yaml')


# --- item 6: huge tracker values --------------------------------------------------------

def test_huge_tracker_values_are_rejected_and_counted(tmp_path, recording, capsys):
    tip = recording.tip.copy()
    rng = np.random.default_rng(0)
    huge = rng.random(tip.shape[0]) < 0.05
    tip[huge, 0] = 1e300
    bag = write_recording(dataclasses.replace(recording, tip=tip), str(tmp_path / 'huge'))
    code, report = _replay(bag, tmp_path / 'out')
    assert code == 0
    assert report['messages']['rejected']['out_of_bounds'] == int(np.count_nonzero(huge))
    assert report['samples'] == tip.shape[0] - int(np.count_nonzero(huge))
    assert report['tip_error_m']['max'] < 0.01
    tip[:, 0] = 1e300                                       # all of them: a clear error
    bag = write_recording(dataclasses.replace(recording, tip=tip), str(tmp_path / 'all'))
    for command in (['replay', bag, '--out', str(tmp_path / 'o2'), '--no-plots'],
                    ['discover', bag, '--out', str(tmp_path / 'o3'), '--no-plots']):
        assert main(command) == 1
        _one_line_error(capsys)


# --- item 7: laws outside their calibrated range ---------------------------------------

def test_replay_warns_about_laws_outside_the_calibrated_range(tmp_path, capsys):
    stamps, tensions = hold_profile(np.array([2.0, 13.0]), hold_s=2.0, ramp_s=1.0)
    rec = simulate(ArmParams(), stamps, tensions, noise=Noise(), seed=1, start_time=START)
    code, report = _replay(write_recording(rec, str(tmp_path / 'hi')), tmp_path / 'out')
    assert code == 0
    err = capsys.readouterr().err
    n = report['outside_calibrated_range']
    measured = np.interp(rec.tracker_stamps, rec.tension_stamps, rec.tensions[:, 0])
    assert abs(n - int(np.count_nonzero(measured > 11.0))) <= 3
    assert f'warning: {n} of {report["samples"]} poses evaluate a stiffness law outside' in err


# --- items 3, 12, 15: outputs ----------------------------------------------------------

def test_second_run_on_one_out_is_refused(tmp_path, recording, capsys):
    bag = write_recording(recording, str(tmp_path / 'bag'))
    out = tmp_path / 'out'
    with OutputDir(str(out), [bag], 'softarm replay'):
        assert main(['replay', bag, '--out', str(out), '--no-plots']) == 1
        _one_line_error(capsys, 'another softarm replay is writing to')
    assert main(['replay', bag, '--out', str(out), '--no-plots']) == 0


def test_interrupted_write_leaves_the_old_outputs(tmp_path, recording):
    bag = write_recording(recording, str(tmp_path / 'bag'))
    out = tmp_path / 'out'
    code, before = _replay(bag, out)
    assert code == 0
    old = (out / 'replay.json').read_bytes()
    with pytest.raises(KeyboardInterrupt):
        with OutputDir(str(out), [bag]) as partial:
            write_recording(recording, partial.path('predictions'))
            (tmp_path / 'marker').write_text('x')
            raise KeyboardInterrupt
    assert (out / 'replay.json').read_bytes() == old
    assert sorted(os.listdir(out)) == ['.softarm.lock', 'predictions', 'replay.json']
    back, _ = read_recording(str(out / 'predictions'))
    assert back.tracker_stamps.size == recording.tracker_stamps.size


def test_out_inside_a_bag_is_refused(tmp_path, recording, capsys):
    bag = write_recording(recording, str(tmp_path / 'bag'))
    before = {f: os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag)}
    for out in (bag, os.path.join(bag, 'sub')):
        assert main(['replay', bag, '--out', out, '--no-plots']) == 1
        _one_line_error(capsys, 'inside the bag')
    assert {f: os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag)} == before
    other = write_recording(recording, str(tmp_path / 'other'))
    assert main(['replay', bag, '--out', other, '--no-plots']) == 1
    _one_line_error(capsys, 'is a bag')
    with pytest.raises(CommandError, match='inside the bag'):
        OutputDir(os.path.join(other, 'x', 'y'))


# --- item 13: simulate arguments -------------------------------------------------------

@pytest.mark.parametrize('args, words', [
    (['--tension-rate', '0'], '--tension-rate must be in (0, '),
    (['--tracker-rate', '-5'], '--tracker-rate must be in (0, '),
    (['--tension-rate', '90000', '--duration', '1e6'], 'shorten --duration'),
    (['--tension-noise', 'nan'], '--tension-noise must be a finite number'),
    (['--tracker-noise', '-1'], '--tracker-noise must be >= 0'),
    (['--duration', '0'], '--duration must be > 0 s'),
    (['--duration', 'inf'], '--duration must be a finite number'),
    (['--start-time', '-1'], '--start-time must be in'),
])
def test_simulate_refuses_bad_arguments(tmp_path, capsys, args, words):
    out = tmp_path / 'sim'
    assert main(['simulate', '--out', str(out), *args]) == 1
    _one_line_error(capsys, words)
    assert not out.exists()


# --- item 14: clear messages for a damaged metadata.yaml -------------------------------

@pytest.mark.parametrize('edit, words', [
    (lambda t: 'message_count: x'.join(t.rsplit('message_count: ', 1)),
     'message_count must be'),
    (lambda t: re.sub(r'relative_file_paths:\n *- ', 'relative_file_paths: ', t),
     'relative_file_paths must be a list'),
    (lambda t: t.replace('rosbag2_bagfile_information', 'other', 1), 'not a rosbag2'),
    (lambda t: t + '\n  custom_data: text\n', 'custom_data must be a mapping'),
    (lambda t: t[:40] + ': [', 'not valid YAML'),
])
def test_damaged_metadata_yaml_is_a_clear_error(tmp_path, recording, capsys, edit, words):
    bag = write_recording(recording, str(tmp_path / 'bag'))
    meta = os.path.join(bag, 'metadata.yaml')
    with open(meta, encoding='utf-8') as stream:
        text = stream.read()
    with open(meta, 'w', encoding='utf-8') as stream:
        stream.write(edit(text))
    for command in ('replay', 'discover'):
        assert main([command, bag, '--out', str(tmp_path / command), '--no-plots']) == 1
        _one_line_error(capsys, words)


def test_damage_message_names_the_option_not_another_command(tmp_path, recording, capsys):
    bag = write_recording(recording, str(tmp_path / 'bag'))
    mcap = next(os.path.join(bag, f) for f in os.listdir(bag) if f.endswith('.mcap'))
    with open(mcap, 'r+b') as stream:
        stream.truncate(os.path.getsize(mcap) // 2)
    for command in (['discover', bag, '--out', str(tmp_path / 'd'), '--no-plots'],
                    ['calibrate', bag, '--out', str(tmp_path / 'c.yaml')]):
        assert main(command) == 1
        line = _one_line_error(capsys, 'use --salvage')
        assert 'softarm replay' not in line


def test_recording_rejects_nothing_it_should_keep(recording, tmp_path):
    """The clean synthetic bag: every message used (the defaults reject no noise)."""
    rec = Recording(recording.tension_stamps, np.maximum(recording.tensions, -0.1),
                    recording.tracker_stamps, recording.tip, recording.tip_phi)
    _, account = read_recording(write_recording(rec, str(tmp_path / 'b')))
    assert account['rejected'] == {} and account['used'] == account['read']


def test_through_node_agrees_when_both_sides_fail_on_the_same_inputs(tmp_path):
    # AE = 10 N: lambda^2 = 1 + 2 N / AE < 0 once T1 + T2 > 5 N, live and offline alike.
    stamps, tensions = hold_profile([2.0, 7.0, 3.0], hold_s=0.6, ramp_s=0.15)
    params = ArmParams(ae=dataclasses.replace(ArmParams().ae, coefficients=(10.0,)))
    rec = simulate(ArmParams(), stamps, tensions, seed=6, start_time=START)
    bag = write_recording(rec, str(tmp_path / 'bag'))
    path = tmp_path / 'ae.yaml'
    from softarm_model.model import save_params
    save_params(params, str(path))
    code, report = _replay(bag, tmp_path / 'o', '--through-node', '--params', str(path))
    node = report['through_node']
    assert node['failed_both'] > 5 and node['answered'] == node['published'] - \
        node['failed_both']
    assert node['max_difference_m'] <= 1e-9
    assert code == 0 and node['agrees'] is True        # before: DIFFERS, exit 2


def _crcless_chunk_with_a_bad_channel_id(path):
    """Zero the first chunk's CRC and flip the channel id of its first message."""
    import struct
    with open(path, 'rb') as stream:
        data = bytearray(stream.read())
    pos = 8                                            # after the magic
    while data[pos] != 0x06:                           # chunk opcode
        pos += 9 + struct.unpack_from('<Q', data, pos + 1)[0]
    body = pos + 9
    struct.pack_into('<I', data, body + 24, 0)         # uncompressed_crc: 0 (none)
    clen = struct.unpack_from('<I', data, body + 28)[0]
    records = body + 32 + clen + 8
    inner = records
    while data[inner] != 0x05:                         # first message record
        inner += 9 + struct.unpack_from('<Q', data, inner + 1)[0]
    data[inner + 9] ^= 0x40                            # its channel id
    with open(path, 'wb') as stream:
        stream.write(bytes(data))


def test_salvage_survives_a_damaged_channel_id_in_a_crcless_chunk(tmp_path, recording):
    bag = write_recording(recording, str(tmp_path / 'bag'))
    mcap = next(os.path.join(bag, f) for f in os.listdir(bag) if f.endswith('.mcap'))
    _crcless_chunk_with_a_bad_channel_id(mcap)
    with pytest.raises(ValueError, match='never defined .* use --salvage'):
        read_recording(bag)
    back, account = read_recording(bag, salvage=True)     # before: fatal even so
    assert account['rejected']['unreadable'] == 1
    assert account['read'] == recording.tension_stamps.size + recording.tracker_stamps.size
    assert back.tension_stamps.size + back.tracker_stamps.size == account['read'] - 1
    assert any('damaged channel ids' in p for d in account['damage'] for p in d['problems'])


def test_salvage_reads_on_after_zeros_in_a_message_index(tmp_path, recording):
    import struct
    bag = write_bag(str(tmp_path / 'bag'), recording_topics(recording), compression='zstd',
                    chunk_size=32 * 1024)
    mcap = next(os.path.join(bag, f) for f in os.listdir(bag) if f.endswith('.mcap'))
    with open(mcap, 'rb') as stream:
        data = bytearray(stream.read())
    pos, chunks, index = 8, 0, []
    while data[pos] != 0x02:                           # up to the footer
        end = pos + 9 + struct.unpack_from('<Q', data, pos + 1)[0]
        chunks += data[pos] == 0x06
        if data[pos] == 0x07 and chunks == 1:          # the first chunk's message indexes
            index = [index[0] if index else pos, end]
        pos = end
    assert chunks >= 2, 'the bag must span two chunks'
    zeros = min(4096, index[1] - index[0])             # inside the indexes only
    assert zeros > 500
    data[index[0]:index[0] + zeros] = bytes(zeros)
    with open(mcap, 'wb') as stream:
        stream.write(bytes(data))
    back, account = read_recording(bag, salvage=True)  # before: the second chunk was lost
    assert back.tension_stamps.size == recording.tension_stamps.size
    assert back.tracker_stamps.size == recording.tracker_stamps.size
    assert account['rejected'] == {}
    assert any('skipped' in p for d in account['damage'] for p in d['problems'])
