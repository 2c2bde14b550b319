"""
The one input contract: node and bag reader judge every tension sample alike.

The node (over real topics) and the bag reader (on a real MCAP) give the same verdict, with
the same reason name, for the same malformed and noisy tension samples.
"""
from collections import Counter
import json
import math

from node_helpers import Harness, qos
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from softarm_model.bag import cdr, read_recording, Topic, write_bag
from softarm_model.bag.recording_io import _tensions, TENSIONS, TRACKER
from softarm_model.bag.storage import read_bag
from softarm_model.cli import main
from softarm_model.model import ArmParams, save_params
from softarm_model.model.inputs import NEGATIVE_TOLERANCE_N, REASONS, verdict
from softarm_model.ros import convert as ros_convert

NAN, INF = math.nan, math.inf


def _cases(a, b):
    """(names, efforts, position, (sec, nanosec) or None for "a fresh stamp") samples."""
    return [
        ((a, b), (1.0, 2.0), (), None),
        ((b, a), (2.0, 1.0), (), None),                      # any order
        ((a, b), (-0.03, 3.0), (), None),                    # load-cell noise at slack
        ((a, b), (4.0, -0.02), (0.0, 0.0), None),            # with positions
        ((a, b), (1e300, 0.0), (), None),                    # finite: the gate passes it
        ((a, b), (NAN, 1.0), (), None),
        ((a, b), (1.0, INF), (), None),
        ((a, b), (-INF, -1.0), (), None),
        ((a, b), (-5.0, 1.0), (), None),
        ((a, b), (1.0,), (), None),
        ((a,), (1.0, 2.0), (), None),
        ((a, b), (1.0, 2.0), (0.0,), None),                  # position of another length
        ((a, a), (1.0, 2.0), (), None),
        ((a, b, 'elbow'), (1.0, 2.0, 3.0), (), None),
        (('x', 'y'), (1.0, 2.0), (), None),
        ((b,), (1.0,), (), None),
        ((), (), (), None),
        ((a, b), (1.0, 2.0), (), (0, 0)),                    # unstamped
        ((a, b), (1.0, 2.0), (), (-3, 0)),                   # before 1970
        ((a, b), (1.0, 2.0), (), (5, 1_500_000_000)),        # nanosec out of range
    ]


def _noise_cases(a, b, tolerance):
    return [((a, b), (-0.999 * tolerance, 1.0), (), None),
            ((a, b), (1.0, -1.001 * tolerance), (), None),
            ((a, b), (-tolerance, -tolerance), (), None)]


def _msg(names, efforts, position, stamp_ns):
    msg = JointState(name=list(names), effort=[float(e) for e in efforts],
                     position=[float(p) for p in position])
    sec, nsec = stamp_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
    return msg


def _node_verdicts(h, messages):
    """Send each message over the topic; return the node's reason for it ('' accepted)."""
    node = h.node
    verdicts = []
    for msg in messages:
        rejected = dict(node._rejected)
        accepted = node._counts['accepted']
        received = node._counts['received']
        h.send(msg)
        h.spin_until(lambda: node._counts['received'] > received)
        if node._counts['accepted'] > accepted:
            verdicts.append('')
        else:
            verdicts.append(next(r for r, n in node._rejected.items() if n > rejected[r]))
    return verdicts


def _bag_verdicts(tmp_path, messages, tendon_names, tolerance):
    payloads = [cdr.encode('sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': m.header.stamp.sec, 'nanosec': m.header.stamp.nanosec},
                   'frame_id': ''},
        'name': list(m.name), 'position': list(m.position), 'velocity': [],
        'effort': list(m.effort)}) for m in messages]
    t0 = 1_800_000_000 * 10 ** 9
    pose = cdr.encode('geometry_msgs/msg/PoseStamped', {
        'header': {'stamp': {'sec': 1_800_000_000, 'nanosec': 0}, 'frame_id': 'softarm_base'},
        'pose': {'position': {'x': 0.15, 'y': 0.0, 'z': 0.0},
                 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}})
    path = write_bag(str(tmp_path / 'contract'), [
        Topic(TENSIONS, 'sensor_msgs/msg/JointState',
              [t0 + i for i in range(len(payloads))], payloads),
        Topic(TRACKER, 'geometry_msgs/msg/PoseStamped', [t0], [pose])])
    topic = read_bag(path).topics[TENSIONS]
    assert [bytes(p) for p in topic.payloads] == payloads          # the real file's bytes
    reasons = list(_tensions(topic, tuple(tendon_names), tolerance).reasons)
    _, account = read_recording(path, tendon_names=tendon_names,
                                negative_tolerance=tolerance)
    counts = Counter(r for r in reasons if r)
    assert account['topics'][TENSIONS]['rejected'] == dict(sorted(counts.items()))
    return reasons


@pytest.mark.parametrize('tendon_names, tolerance', [
    (('tendon_1', 'tendon_2'), None),                  # the defaults of both
    (('left', 'right'), 0.05),
    (('t_a', 't_b'), 0.0),
])
def test_node_and_bag_reader_give_the_same_verdicts(tmp_path, tendon_names, tolerance):
    overrides = {'qos.input.reliability': 'reliable', 'qos.input.depth': 1000,
                 'tendon_names': list(tendon_names), 'markers.enabled': False}
    if tolerance is not None:
        overrides['negative_tolerance'] = tolerance
    h = Harness(overrides=overrides, input_qos=qos(reliable=True, depth=1000))
    try:
        tol = NEGATIVE_TOLERANCE_N if tolerance is None else tolerance
        cases = _cases(*tendon_names) + _noise_cases(*tendon_names, tol)
        start = h.now_ns() - 10 ** 9
        messages = []
        for i, (names, efforts, position, stamp) in enumerate(cases):
            fresh = divmod(start + i * 1000, 10 ** 9)
            messages.append(_msg(names, efforts, position, stamp or fresh))
        node = _node_verdicts(h, messages)
    finally:
        h.close()
    bag = _bag_verdicts(tmp_path, messages, tendon_names, tol)
    pure = [verdict(m.name, m.effort, tendon_names, tol,
                    stamp=(m.header.stamp.sec, m.header.stamp.nanosec),
                    other_lengths=(len(m.position), len(m.velocity))) for m in messages]
    assert node == bag == pure
    assert set(node) - {''} <= set(REASONS)
    # What the cases are: good and noisy accepted, every malformed kind rejected by name.
    noise = [''] * 2 if tol >= 0.03 else ['negative'] * 2      # -0.03 and -0.02 N
    assert node[:5] == ['', '', *noise, '']
    assert node[5:20] == ['non_finite'] * 3 + ['negative'] + ['length_mismatch'] * 3 + \
        ['duplicate_name', 'unknown_name', 'unknown_name', 'missing_name', 'missing_name',
         'unstamped', 'invalid_stamp', 'invalid_stamp']
    noisy = node[20:]
    assert noisy == (['', 'negative', ''] if tol else ['', '', ''])


def test_replay_and_through_node_take_the_contract_from_the_params_file(tmp_path):
    """A params file's tendon_names and negative_tolerance reach the bag reader."""
    stamp = 1_800_000_000 * 10 ** 9
    msgs = [_msg(('l', 'r'), (2.0 + 0.01 * i, -0.08 if i % 2 else 0.0), (),
                 divmod(stamp + i * 10 ** 7, 10 ** 9)) for i in range(200)]
    path = tmp_path / 'p.yaml'
    save_params(ArmParams(), str(path), extra={'tendon_names': ['l', 'r'],
                                               'negative_tolerance': 0.05})
    reasons = _bag_verdicts(tmp_path, msgs, ('l', 'r'), 0.05)
    assert Counter(reasons) == {'': 100, 'negative': 100}
    from softarm_model.commands.replay import input_settings
    assert input_settings(str(path)) == (('l', 'r'), 0.05)
    assert input_settings(None) == (('tendon_1', 'tendon_2'), NEGATIVE_TOLERANCE_N)
    out = tmp_path / 'out'
    assert main(['replay', str(tmp_path / 'contract'), '--params', str(path), '--out',
                 str(out), '--no-plots']) == 0
    report = json.loads((out / 'replay.json').read_text())
    assert report['messages']['topics'][TENSIONS]['rejected'] == {'negative': 100}


def test_pure_gate_matches_convert_for_float64_values():
    for values in ([0.0], [-0.1], [-0.2], [NAN], [INF], [3.0]):
        want = verdict(('a',), values, ('a',), 0.15)
        try:
            ros_convert.check_tensions(values, 0.15)
            got = ''
        except ros_convert.RejectedInput as err:
            got = err.reason
        assert got == want
    np.testing.assert_array_equal(ros_convert.check_tensions([-0.1, 2.0], 0.15), [0.0, 2.0])
