"""Bag I/O: round trips, independent readers, the Jazzy layout, damage and the account."""
import json
import os
import shutil

from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from softarm_model.analysis.recording import Recording
from softarm_model.analysis.simulate import hold_profile, simulate
from softarm_model.bag import cdr
from softarm_model.bag import read_recording, recording_topics, Topic, write_bag, \
    write_recording
from softarm_model.bag.msgdefs import schema_text, type_hash
from softarm_model.bag.recording_io import prediction_topics, stamps_ns, SYNTHETIC_LABEL, \
    TENSIONS, TRACKER
from softarm_model.model import ArmParams, solve
import yaml

START = 1767225600.0
COMPRESSIONS = (None, 'zstd', 'lz4')
JAZZY = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def recording():
    """Simulate a short SYNTHETIC recording with markers (about 5 s, 100 Hz / 50 Hz)."""
    stamps, tensions = hold_profile([1.0, 6.0, 3.0], hold_s=1.0, ramp_s=0.5)
    return simulate(ArmParams(), stamps, tensions, seed=4, start_time=START, markers=3,
                    description='test recording')


def _bag(tmp_path, recording, name='bag', **kwargs):
    return write_recording(recording, str(tmp_path / name), **kwargs)


@pytest.mark.parametrize('compression', COMPRESSIONS)
def test_round_trip_is_exact(tmp_path, recording, compression):
    """What we write reads back to the same arrays, labels and metadata."""
    back, account = read_recording(_bag(tmp_path, recording, compression=compression))
    for name in ('tension_stamps', 'tensions', 'tracker_stamps', 'tip', 'marker_stamps',
                 'markers'):
        np.testing.assert_array_equal(getattr(back, name), getattr(recording, name), name)
    np.testing.assert_allclose(back.tip_phi, recording.tip_phi, rtol=0, atol=1e-15)
    assert back.synthetic and back.description == 'test recording'
    for key in ('seed', 'noise', 'marker_arc_positions'):
        assert back.metadata[key] == recording.metadata[key]
    n = recording.tension_stamps.size + 2 * recording.tracker_stamps.size
    assert account['read'] == account['used'] == n and account['rejected'] == {}


@pytest.mark.parametrize('compression', COMPRESSIONS)
def test_rosbags_decodes_every_message(tmp_path, recording, compression):
    """The independent rosbags reader decodes every message we write, with our values."""
    predictions = _predictions(recording)
    path = _bag(tmp_path, recording, compression=compression, predictions=predictions)
    seen = {}
    with Reader(path) as reader:
        assert reader.ros_distro == 'jazzy'
        for conn in reader.connections:
            assert conn.digest == type_hash(conn.msgtype)
            assert conn.msgdef.data == schema_text(conn.msgtype)
        for conn, log_time, raw in reader.messages():
            msg = JAZZY.deserialize_cdr(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((log_time, msg))
        assert reader.message_count == sum(len(v) for v in seen.values())
    tensions = seen[TENSIONS]
    assert len(tensions) == recording.tension_stamps.size
    efforts = np.array([m.effort for _, m in tensions])
    np.testing.assert_array_equal(efforts, recording.tensions)
    assert all(list(m.name) == ['tendon_1', 'tendon_2'] for _, m in tensions)
    assert all(t == m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec
               for t, m in tensions)
    tips = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                     for _, m in seen[TRACKER]])
    np.testing.assert_array_equal(tips, recording.tip)
    quat = np.array([[m.pose.orientation.z, m.pose.orientation.w] for _, m in seen[TRACKER]])
    np.testing.assert_allclose(2 * np.arctan2(quat[:, 0], quat[:, 1]), recording.tip_phi,
                               atol=1e-12)
    markers = np.array([[[p.position.x, p.position.y] for p in m.poses]
                        for _, m in seen['/tracker/markers']])
    np.testing.assert_array_equal(markers, recording.markers[..., :2])
    shape = seen['/softarm/shape']
    assert len(shape) == recording.tracker_stamps.size
    assert all(len(m.poses) == ArmParams().nodes for _, m in shape)
    np.testing.assert_array_equal([m.poses[-1].pose.position.y for _, m in shape],
                                  predictions['y'][:, -1])
    np.testing.assert_array_equal([m.data for _, m in seen['/softarm/tip_error']],
                                  predictions['tip_error'])


def _predictions(recording):
    result = solve(ArmParams(), np.maximum(recording.tensions[:recording.tracker_stamps.size],
                                           0.0))
    return {'stamps': recording.tracker_stamps, 'x': result.x, 'y': result.y,
            'phi': result.phi, 'tip_error': np.linspace(0.0, 1e-3, result.x.shape[0])}


def test_rclpy_agrees_with_our_bytes(recording):
    """Decode our bytes with rclpy to the same messages; decode rclpy's (junk and all)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import Path
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    classes = {'sensor_msgs/msg/JointState': JointState, 'nav_msgs/msg/Path': Path,
               'geometry_msgs/msg/PoseStamped': PoseStamped, 'std_msgs/msg/Float64': Float64,
               'geometry_msgs/msg/PoseArray': PoseArray}
    topics = recording_topics(recording) + prediction_topics(_predictions(recording))
    assert {t.msgtype for t in topics} == set(classes)
    for topic in topics:
        for ours in topic.payloads[:5]:
            msg = deserialize_message(ours, classes[topic.msgtype])
            theirs = serialize_message(msg)
            assert len(theirs) >= len(ours)
            assert cdr.decode(topic.msgtype, theirs) == cdr.decode(topic.msgtype, ours)
            assert cdr.encode(topic.msgtype, cdr.decode(topic.msgtype, theirs)) == ours


def test_exact_lengths_and_zero_padding():
    """No junk: a JointState of two tendons is 84 bytes, a PoseStamped in softarm_base 92."""
    joint = cdr.encode('sensor_msgs/msg/JointState',
                       {'header': {'stamp': {'sec': 5, 'nanosec': 7}},
                        'name': ['tendon_1', 'tendon_2'], 'effort': [1.5, 2.5]})
    # 4 header + stamp 8 + '' 5 (pad 3) + 2 names of 13 (pad 3) + 3 counts + pad 4 + 2 doubles
    assert len(joint) == 84
    assert joint[17:20] == b'\0\0\0' and joint[-16:] == np.array([1.5, 2.5]).tobytes()
    pose = cdr.encode('geometry_msgs/msg/PoseStamped',
                      {'header': {'frame_id': 'softarm_base'}, 'pose': {}})
    assert len(pose) == 4 + 32 + 56 and pose[-8:] == np.array([1.0]).tobytes()  # w = 1


def test_bulk_decode_equals_one_by_one(recording):
    """decode_many (by offsets) gives what decode gives message by message."""
    topic = recording_topics(recording)[2]      # markers: PoseArray
    odd = cdr.encode(topic.msgtype, {'header': {'frame_id': 'other'}, 'poses': [{}]})
    payloads = topic.payloads[:7] + [odd, b'\0\1\0\0\1'] + topic.payloads[7:9]
    groups = cdr.decode_many(topic.msgtype, payloads)
    assert sorted(i for g in groups for i in g.index) == list(range(len(payloads)))
    for group in groups:
        if group.error:
            assert list(group.index) == [8]
            continue
        for row, i in enumerate(group.index):
            one = cdr.decode(topic.msgtype, payloads[i])
            xs = [p['position']['x'] for p in one['poses']]
            np.testing.assert_array_equal(group.columns['poses.position.x'][row], xs)
            assert group.template['header']['frame_id'] == one['header']['frame_id']


def test_metadata_yaml_is_jazzy_layout(tmp_path, recording):
    """metadata.yaml: version 9, Jazzy's fields in order, v9 QoS list, labels, file name."""
    path = _bag(tmp_path, recording, name='jazzy')
    with open(os.path.join(path, 'metadata.yaml'), encoding='utf-8') as stream:
        doc = yaml.safe_load(stream)
    assert list(doc) == ['rosbag2_bagfile_information']
    info = doc['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['jazzy_0.mcap'] and info['ros_distro'] == 'jazzy'
    first = min(recording.tension_stamps[0], recording.tracker_stamps[0])
    assert info['starting_time']['nanoseconds_since_epoch'] == stamps_ns([first])[0]
    n = recording.tension_stamps.size + 2 * recording.tracker_stamps.size
    assert info['message_count'] == n == info['files'][0]['message_count']
    assert list(info['files'][0]) == ['path', 'starting_time', 'duration', 'message_count']
    entry = info['topics_with_message_count'][0]
    assert list(entry) == ['topic_metadata', 'message_count']
    meta = entry['topic_metadata']
    assert list(meta) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                          'type_description_hash']
    assert meta['serialization_format'] == 'cdr'
    qos = meta['offered_qos_profiles']
    assert isinstance(qos, list) and qos[0]['reliability'] == 'reliable'
    assert qos[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert info['custom_data']['softarm.synthetic'] == 'true'
    assert info['custom_data']['softarm.label'] == SYNTHETIC_LABEL

    with open(os.path.join(path, 'jazzy_0.mcap'), 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            assert schema.data.decode() == schema_text(schema.name)
            assert channel.metadata['topic_type_hash'] == type_hash(schema.name)
            assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == qos
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        inner = yaml.safe_load(records['rosbag2']['serialized_metadata'])
        assert inner == info
        for _, channel, message in reader.iter_messages():
            assert message.sequence == 0 and message.log_time == message.publish_time


def test_schema_text_lists_dependencies_depth_first():
    """Path's schema: its .msg, then each dependency once, depth first in sorted order."""
    text = schema_text('nav_msgs/msg/Path')
    names = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert names == ['geometry_msgs/PoseStamped', 'geometry_msgs/Pose', 'geometry_msgs/Point',
                     'geometry_msgs/Quaternion', 'std_msgs/Header', 'builtin_interfaces/Time']
    assert text.count('\n' + '=' * 80 + '\nMSG: ') == 6
    assert text.startswith('# An array of poses that represents a Path')


def _truncate(path, size):
    with open(path, 'rb') as stream:
        data = stream.read()
    with open(path, 'wb') as stream:
        stream.write(data[:size])


def _chunks(path):
    """(offset, length) of each chunk record, from the summary (independent reader)."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def _chunk_message_counts(path):
    """Messages in each chunk, from an independent reader (chunks hold log-time runs)."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        ends = [c.message_end_time for c in reader.get_summary().chunk_indexes]
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
    edges = np.searchsorted(times, ends, side='right')
    return np.diff(np.concatenate([[0], edges])).tolist()


@pytest.mark.parametrize('compression', (None, 'zstd'))
def test_truncated_bag_error_and_salvage(tmp_path, recording, compression):
    """A cut file names itself and how far it reads; salvage keeps that and counts the rest."""
    path = write_bag(str(tmp_path / 'cut'), recording_topics(recording),
                     compression=compression, chunk_size=20000)
    data = os.path.join(path, 'cut_0.mcap')
    chunks = _chunks(data)
    per_chunk = _chunk_message_counts(data)
    assert len(chunks) >= 3
    start, length = chunks[1]
    _truncate(data, start + length // 2)
    with pytest.raises(ValueError) as err:
        read_recording(path)
    message = str(err.value)
    assert data in message and 'truncated' in message
    assert f'readable up to byte {start} of {start + length // 2} ({per_chunk[0]} ' \
           f'messages)' in message
    back, account = read_recording(path, salvage=True)
    n = recording.tension_stamps.size + 2 * recording.tracker_stamps.size
    assert account['read'] == n      # metadata.yaml says how many there were
    assert account['used'] + sum(account['rejected'].values()) == n
    recovered = account['damage'][0]['messages_recovered']
    assert account['rejected']['unreadable'] == n - recovered
    # The whole first chunk comes back, and the records of the cut one up to the cut when
    # uncompressed (zstd decodes by 128 KiB blocks: these small chunks are one block).
    assert recovered < per_chunk[0] + per_chunk[1]
    assert recovered > per_chunk[0] if compression is None else recovered == per_chunk[0]
    # What was kept is the start of the recording, unchanged.
    k = back.tension_stamps.size
    np.testing.assert_array_equal(back.tensions, recording.tensions[:k])
    np.testing.assert_array_equal(back.tension_stamps, recording.tension_stamps[:k])


def test_salvage_of_bare_mcap_counts_only_what_it_can_know(tmp_path, recording):
    """A bare .mcap cut short: no metadata.yaml says how many were lost, and we say so."""
    path = write_bag(str(tmp_path / 'bare'), recording_topics(recording), chunk_size=20000)
    data = os.path.join(path, 'bare_0.mcap')
    start, length = _chunks(data)[1]
    _truncate(data, start + 5)
    back, account = read_recording(data, salvage=True)
    damage = account['damage'][0]
    assert damage['lost_count_known'] is False and damage['readable_bytes'] == start
    assert account['read'] == account['used'] == damage['messages_recovered']


def test_corrupt_chunk_error_and_salvage(tmp_path, recording):
    """A damaged chunk: exact offset in the error; salvage skips it and counts its messages."""
    path = write_bag(str(tmp_path / 'bad'), recording_topics(recording), compression='zstd',
                     chunk_size=20000)
    data = os.path.join(path, 'bad_0.mcap')
    start, length = _chunks(data)[1]
    per_chunk = _chunk_message_counts(data)
    with open(data, 'r+b') as stream:
        stream.seek(start + length // 2)
        byte = stream.read(1)
        stream.seek(start + length // 2)
        stream.write(bytes([byte[0] ^ 0xFF]))
    with pytest.raises(ValueError) as err:
        read_recording(path)
    assert f'corrupt at byte {start}' in str(err.value)
    assert f'readable up to byte {start} of {os.path.getsize(data)}' in str(err.value)
    back, account = read_recording(path, salvage=True)
    n = recording.tension_stamps.size + 2 * recording.tracker_stamps.size
    assert account['read'] == n
    # Exactly the bad chunk's messages are lost (counted from its message indexes).
    assert account['rejected'] == {'unreadable': per_chunk[1]}
    assert account['used'] == n - per_chunk[1]
    # The messages after the bad chunk are still there.
    np.testing.assert_array_equal(back.tensions[-5:], recording.tensions[-5:])


def test_not_an_mcap_and_missing_bag(tmp_path):
    """Garbage and absent paths give clear errors."""
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'hello world, not a bag' * 10)
    with pytest.raises(ValueError, match='not an MCAP file'):
        read_recording(str(junk))
    with pytest.raises(ValueError, match='no bag at'):
        read_recording(str(tmp_path / 'nothing'))


def test_missing_topic_lists_topics_present(tmp_path, recording):
    """Without the tracker topic the error names it and lists what the bag holds."""
    tensions = recording_topics(recording)[0]
    other = Topic('/rosout_like', 'std_msgs/msg/Float64', [10 ** 18],
                  [cdr.encode('std_msgs/msg/Float64', {'data': 1.0})])
    path = write_bag(str(tmp_path / 'no_tracker'), [tensions, other])
    with pytest.raises(ValueError) as err:
        read_recording(path)
    message = str(err.value)
    assert '/tracker/tip_pose (geometry_msgs/msg/PoseStamped) is missing' in message
    assert '/softarm/tendon_tensions (sensor_msgs/msg/JointState)' in message
    assert '/rosout_like (std_msgs/msg/Float64)' in message


def test_wrong_type_on_required_topic(tmp_path, recording):
    """A required topic with another message type says which type it has."""
    tensions, tracker = recording_topics(recording)[:2]
    wrong = Topic(TRACKER, tensions.msgtype, tensions.log_times[:3], tensions.payloads[:3])
    path = write_bag(str(tmp_path / 'wrong'), [tensions, wrong])
    with pytest.raises(ValueError, match='/tracker/tip_pose has message type '
                                         'sensor_msgs/msg/JointState; expected '
                                         'geometry_msgs/msg/PoseStamped'):
        read_recording(path)


def test_out_of_order_messages_are_sorted(tmp_path, recording):
    """Messages logged out of stamp order come back sorted, pairs intact, counted."""
    tensions, tracker = recording_topics(recording)[:2]
    rng = np.random.default_rng(0)
    swap = rng.permutation(len(tensions.payloads))
    shuffled = Topic(tensions.name, tensions.msgtype, tensions.log_times,
                     [tensions.payloads[i] for i in swap])
    path = write_bag(str(tmp_path / 'shuffled'), [shuffled, tracker])
    back, account = read_recording(path)
    np.testing.assert_array_equal(back.tension_stamps, recording.tension_stamps)
    np.testing.assert_array_equal(back.tensions, recording.tensions)
    assert account['rejected'] == {} and account['reordered'] > len(swap) // 2
    assert account['topics'][TENSIONS]['reordered'] == account['reordered']


def _joint(stamp, names, effort):
    sec, nsec = divmod(stamp, 10 ** 9)
    return cdr.encode('sensor_msgs/msg/JointState',
                      {'header': {'stamp': {'sec': sec, 'nanosec': nsec}}, 'name': names,
                       'effort': effort})


def _pose(stamp, position, quaternion=(0, 0, 0, 1), frame='softarm_base'):
    sec, nsec = divmod(stamp, 10 ** 9)
    x, y, z, w = quaternion
    return cdr.encode('geometry_msgs/msg/PoseStamped', {
        'header': {'stamp': {'sec': sec, 'nanosec': nsec}, 'frame_id': frame},
        'pose': {'position': dict(zip('xyz', position)),
                 'orientation': {'x': x, 'y': y, 'z': z, 'w': w}}})


def test_account_adds_up_with_malformed_messages(tmp_path):
    """Each kind of bad message is rejected by its reason; every message is accounted."""
    t0 = int(START * 1e9)
    ms = 10 ** 6
    good = ['tendon_1', 'tendon_2']
    tension_msgs = [_joint(t0 + i * 10 * ms, good, [2.0 + 0.1 * i, 0.0]) for i in range(10)]
    tension_msgs += [
        _joint(t0 + 101 * ms, ['tendon_1', 'tendon_3'], [1.0, 0.0]),   # unknown name
        _joint(t0 + 102 * ms, ['tendon_1', 'tendon_1'], [1.0, 0.0]),   # duplicate name
        _joint(t0 + 103 * ms, ['tendon_1'], [1.0]),                    # missing tendon
        _joint(t0 + 104 * ms, good, [1.0]),                            # length mismatch
        _joint(t0 + 105 * ms, good, [float('nan'), 0.0]),              # non-finite
        _joint(t0 + 106 * ms, good, [-1.0, 0.0]),                      # clearly negative
        _joint(t0 + 107 * ms, good, [3.0, -0.05]),                     # noise: kept
        _joint(0, good, [1.0, 0.0]),                                   # unstamped
        _joint(t0 + 20 * ms, good, [9.0, 9.0]),                        # duplicate stamp
        _joint(t0 + 108 * ms, good, [1.0, 0.0])[:-3],                  # cut short
    ]
    pose_msgs = [_pose(t0 + i * 20 * ms, (0.14, 0.01 * i, 0.0)) for i in range(5)]
    pose_msgs += [
        _pose(t0 + 51 * ms, (0.14, 0.0, 0.0), frame='world'),         # wrong frame
        _pose(t0 + 52 * ms, (float('inf'), 0.0, 0.0)),                 # non-finite
        _pose(t0 + 53 * ms, (0.14, 0.0, 0.0), quaternion=(0, 0, 0, 0)),  # no rotation
        b'\x00\x01\x00\x00\x01\x02',                                   # undecodable
    ]
    other = [cdr.encode('std_msgs/msg/Float64', {'data': 1.0})] * 3
    topics = [Topic(TENSIONS, 'sensor_msgs/msg/JointState',
                    [t0 + i for i in range(len(tension_msgs))], tension_msgs),
              Topic(TRACKER, 'geometry_msgs/msg/PoseStamped',
                    [t0 + i for i in range(len(pose_msgs))], pose_msgs),
              Topic('/diagnostics_like', 'std_msgs/msg/Float64', [t0] * 3, other)]
    back, account = read_recording(write_bag(str(tmp_path / 'malformed'), topics))
    assert account['rejected'] == {
        'duplicate': 1, 'duplicate_name': 1, 'invalid_quaternion': 1,
        'length_mismatch': 1, 'missing_name': 1, 'negative': 1, 'non_finite': 2,
        'other_topic': 3, 'undecodable': 2, 'unknown_name': 1, 'unstamped': 1,
        'wrong_frame': 1}
    assert account['read'] == len(tension_msgs) + len(pose_msgs) + 3
    assert account['used'] == 11 + 5
    assert account['used'] + sum(account['rejected'].values()) == account['read']
    assert back.tensions.shape == (11, 2) and back.tip.shape == (5, 3)
    assert back.tensions[2, 0] == pytest.approx(2.2)   # the first of the repeated stamps
    assert back.tensions[-1].tolist() == [3.0, -0.05]  # small negative: load-cell noise
    for part in account['topics'].values():
        assert part['used'] + sum(part['rejected'].values()) == part['read']


def test_several_mcap_files_in_one_bag(tmp_path, recording):
    """A split bag (two .mcap files listed in metadata.yaml) reads as one recording."""
    half = recording.tension_stamps.size // 2
    cut = recording.tension_stamps[half]
    pieces = []
    for name, keep in (('a', lambda s: s < cut), ('b', lambda s: s >= cut)):
        tm, km = keep(recording.tension_stamps), keep(recording.tracker_stamps)
        part = Recording(recording.tension_stamps[tm], recording.tensions[tm],
                         recording.tracker_stamps[km], recording.tip[km],
                         recording.tip_phi[km], synthetic=True)
        pieces.append(write_recording(part, str(tmp_path / name)))
    split = tmp_path / 'split'
    split.mkdir()
    shutil.copy(os.path.join(pieces[0], 'a_0.mcap'), split / 'split_0.mcap')
    shutil.copy(os.path.join(pieces[1], 'b_0.mcap'), split / 'split_1.mcap')
    with open(os.path.join(pieces[0], 'metadata.yaml'), encoding='utf-8') as stream:
        doc = yaml.safe_load(stream)
    doc['rosbag2_bagfile_information']['relative_file_paths'] = ['split_0.mcap',
                                                                 'split_1.mcap']
    doc['rosbag2_bagfile_information']['files'] = []
    (split / 'metadata.yaml').write_text(yaml.safe_dump(doc))
    back, account = read_recording(str(split))
    np.testing.assert_array_equal(back.tension_stamps, recording.tension_stamps)
    np.testing.assert_array_equal(back.tip, recording.tip)
    assert account['rejected'] == {}


def test_bare_mcap_keeps_labels(tmp_path, recording):
    """The .mcap alone carries custom_data in its rosbag2 metadata record."""
    path = _bag(tmp_path, recording, name='alone', compression='lz4')
    back, _ = read_recording(os.path.join(path, 'alone_0.mcap'))
    assert back.synthetic and back.description == 'test recording'
    np.testing.assert_array_equal(back.tensions, recording.tensions)


def test_unmeasured_orientation_round_trips(tmp_path, recording):
    """A tracker without orientation (all NaN) is flagged, and comes back as NaN."""
    plain = Recording(recording.tension_stamps, recording.tensions, recording.tracker_stamps,
                      recording.tip, np.full(recording.tip_phi.shape, np.nan))
    back, _ = read_recording(write_recording(plain, str(tmp_path / 'noangle')))
    assert np.all(np.isnan(back.tip_phi)) and not back.synthetic
    mixed = Recording(plain.tension_stamps, plain.tensions, plain.tracker_stamps, plain.tip,
                      np.where(np.arange(plain.tip_phi.size) % 2, np.nan, 0.1))
    with pytest.raises(ValueError, match='tip_phi must be finite'):
        write_recording(mixed, str(tmp_path / 'mixed'))


def test_refuses_to_overwrite_other_files(tmp_path, recording):
    """Writing into a directory that holds other files fails; an old bag is replaced."""
    target = tmp_path / 'busy'
    target.mkdir()
    (target / 'notes.txt').write_text('keep me')
    with pytest.raises(ValueError, match='holds files other than a bag'):
        write_recording(recording, str(target))
    path = _bag(tmp_path, recording, name='again')
    _bag(tmp_path, recording, name='again')
    assert sorted(os.listdir(path)) == ['again_0.mcap', 'metadata.yaml']
    assert json.loads(read_recording(path)[0].metadata['custom_data']['softarm.metadata'])
