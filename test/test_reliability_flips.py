"""
Byte-flip sweep (issue 9, item 9): no message is lost without the damage report saying so.

A small real bag written by our writer (several chunks; plain, zstd, lz4; chunk CRCs on or
zeroed) gets one byte flipped at a time: every record header byte plus a derandomized
sample of the rest (``SOFTARM_FLIP_SWEEP=all``: every byte). ``read_bag(salvage=True)``
must then return every message intact, or report damage whose lost count, with what was
recovered, equals metadata.yaml's message_count.
"""
import collections
import os
import random
import struct

import pytest
from softarm_model.bag import cdr
from softarm_model.bag.storage import read_bag, Topic, write_bag

TENSIONS = '/softarm/tendon_tensions'
TRACKER = '/tracker/tip_pose'
N = 6               # messages per topic
SAMPLE = 80         # random positions per configuration besides the record headers
CONFIGS = [(None, True), (None, False), ('zstd', False), ('lz4', True)]


def _joint(i):
    return cdr.encode('sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': 100 + i, 'nanosec': 0}, 'frame_id': ''},
        'name': ['tendon_1', 'tendon_2'], 'position': [], 'velocity': [],
        'effort': [1.0 * i, 2.0]})


def _pose(i):
    return cdr.encode('geometry_msgs/msg/PoseStamped', {
        'header': {'stamp': {'sec': 100 + i, 'nanosec': 0}, 'frame_id': 'softarm_base'},
        'pose': {'position': {'x': 0.1 * i, 'y': 0.0, 'z': 0.0},
                 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}})


def _records(data, start, end):
    """Yield (offset, opcode, end) of the records framed in data[start:end]."""
    pos = start
    while pos + 9 <= end:
        opcode, length = struct.unpack_from('<BQ', data, pos)
        yield pos, opcode, pos + 9 + length
        pos += 9 + length


def _bag(root, compression, crc):
    """Write the bag; return its .mcap path, its bytes, the messages, the header bytes."""
    topics = [Topic(TENSIONS, 'sensor_msgs/msg/JointState',
                    [10 ** 9 * (100 + i) for i in range(N)], [_joint(i) for i in range(N)]),
              Topic(TRACKER, 'geometry_msgs/msg/PoseStamped',
                    [10 ** 9 * (100 + i) + 5 for i in range(N)], [_pose(i) for i in range(N)])]
    bag = write_bag(os.path.join(root, 'bag'), topics, compression=compression, chunk_size=400)
    mcap = os.path.join(bag, 'bag_0.mcap')
    with open(mcap, 'rb') as stream:
        data = bytearray(stream.read())
    headers = set()
    for pos, opcode, end in _records(data, 8, len(data) - 8):
        headers.update(range(pos, pos + 9))
        if opcode == 0x06:
            if not crc:
                struct.pack_into('<I', data, pos + 9 + 24, 0)      # uncompressed_crc: none
            if compression is None:
                (n,) = struct.unpack_from('<I', data, pos + 9 + 28)
                inner = pos + 9 + 32 + n + 8
                for at, _, _ in _records(data, inner, end):
                    headers.update(range(at, at + 9 + 2))           # with the channel id
    messages = collections.Counter((t.name, lt, p) for t in topics
                                   for lt, p in zip(t.log_times, t.payloads))
    return mcap, bytes(data), messages, sorted(headers)


def _verdict(mcap, data, messages, at, mask, crc):
    flipped = bytearray(data)
    flipped[at] ^= mask
    with open(mcap, 'wb') as stream:
        stream.write(bytes(flipped))
    try:
        bag = read_bag(os.path.dirname(mcap), salvage=True)
    except ValueError as err:
        assert str(err) and '\n' not in str(err)
        return 'error'
    back = collections.Counter((t.name, lt, bytes(p)) for t in bag.topics.values()
                               for lt, p in zip(t.log_times, t.payloads))
    lost = sum(bag.lost.values())
    if back == messages and not lost:
        return 'intact'
    changed = sum((back - messages).values())
    where = f'byte {at} ^ {mask:#x}: {dict(bag.lost)} {bag.damage}'
    if not bag.damage:
        # Without a CRC a flipped payload byte cannot be seen (docs/reliability.md); the
        # count of messages still holds then.
        assert not crc and sum(back.values()) == sum(messages.values()) and not lost, \
            'silent loss at ' + where
        return 'changed_undetectable'
    assert all(d['lost_count_known'] for d in bag.damage), where
    intact, total = sum((back & messages).values()), sum(messages.values())
    assert total - intact <= lost + changed, 'uncounted loss at ' + where
    assert intact + lost <= total, 'over-counted loss at ' + where
    return 'accounted'


@pytest.mark.parametrize('compression, crc', CONFIGS)
def test_no_flipped_byte_drops_a_message_silently(tmp_path, compression, crc):
    mcap, data, messages, headers = _bag(str(tmp_path), compression, crc)
    if os.environ.get('SOFTARM_FLIP_SWEEP') == 'all':
        positions = range(len(data))
    else:
        rest = sorted(set(range(len(data))) - set(headers))
        positions = headers + random.Random(9).sample(rest, SAMPLE)
    counts = collections.Counter(_verdict(mcap, data, messages, at, 0xff, crc)
                                 for at in positions)
    print(f'\nflip sweep {compression} crc={crc} {len(data)} bytes: {dict(counts)}')
    assert sum(counts.values()) == len(positions)
    assert counts['accounted'] > 0 and counts['intact'] > 0
    if crc:
        assert counts['changed_undetectable'] == 0
