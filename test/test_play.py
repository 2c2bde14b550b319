"""
`softarm play` into a live shape_node: the node answers each played tension as ``solve``.

The shipped SYNTHETIC friction sweep (mu = 0.08) is played, its first 66 s at ten times
the recorded speed, from a `softarm play` process into a `shape_node` process; every answer
is checked against the offline prediction for its stamp (friction directions inferred from
the stream up to it) to 1e-9 m.
"""
import os
import signal
import subprocess
import sys
import time

from node_helpers import DOMAIN_ID, ros_env, TOL_M
import numpy as np
from softarm_model.analysis.recording import predict
from softarm_model.bag import cdr, read_bag, read_recording
from softarm_model.bag.recording_io import TENSIONS
from softarm_model.model import ArmParams, save_params
from softarm_model.model.inputs import NEGATIVE_TOLERANCE_N
from softarm_model.ros.harness import NodeRun

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BAG = os.path.join(ROOT, 'bags', 'sweep_friction')
MESSAGES = 6600         # 66 s of the bag (loading, then the first unloading), in 6.6 s


def _play(*args, timeout=60):
    return subprocess.run([sys.executable, '-m', 'softarm_model.cli', 'play', *args],
                          env=ros_env(), capture_output=True, text=True, timeout=timeout)


def test_play_into_a_live_node_gives_the_offline_answers(tmp_path):
    """Every answer of the node to a played message equals predict() for its stamp."""
    params = ArmParams(mu=0.08)
    params_file = tmp_path / 'node.yaml'
    save_params(params, params_file, extra={
        'negative_tolerance': NEGATIVE_TOLERANCE_N, 'markers.enabled': False,
        'qos.input.reliability': 'reliable', 'qos.input.depth': 1000,
        'qos.output.reliability': 'reliable', 'qos.output.depth': 1000,
        'diagnostics_period': 0.2})
    run = NodeRun(str(params_file), DOMAIN_ID, str(tmp_path / 'node.log'), label='test')
    try:
        counts = _node_counts(run)
        run.connect()
        play = subprocess.Popen(
            [sys.executable, '-m', 'softarm_model.cli', 'play', BAG, '--topic',
             run.topics['tendon_tensions'], '--max-messages', str(MESSAGES), '--rate', '10'],
            env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        run.spin_until(lambda: play.poll() is not None, 60.0)
        out, err = play.communicate(timeout=10)
        assert play.returncode == 0, err
        played = [cdr.header_stamp_ns(p)
                  for p in read_bag(BAG).topics[TENSIONS].payloads[:MESSAGES]]
        run.spin_until(lambda: played[-1] in run.answers['tip_pose'], 10.0)
        tips = run.answers['tip_pose']
        run.spin_until(lambda: _all_answered(counts, len(tips)), 30.0)
    finally:
        run.close()
    assert f'played {MESSAGES} tension messages' in out
    assert f"on {run.topics['tendon_tensions']}" in out
    assert set(tips) <= set(played) and played[-1] in tips
    # None lost that DDS delivered: each input the node took was answered (and the answer
    # reached us) or superseded by a newer one waiting; how many it answered is speed,
    # measured by benchmarks/bench_play.py.
    assert _all_answered(counts, len(tips)), (_answer_counts(counts), len(tips))
    recording, _ = read_recording(BAG)
    ts = recording.tension_stamps               # seconds: take the recording's own floats
    want = np.array(sorted(tips)) * 1e-9
    index = np.clip(np.searchsorted(ts, want), 1, ts.size - 1)
    index -= np.abs(ts[index - 1] - want) < np.abs(ts[index] - want)
    assert np.all(np.abs(ts[index] - want) < 1e-6)
    offline = predict(params, recording, stamps=ts[index])
    assert offline.valid.all()
    got = np.array([[cdr.decode('geometry_msgs/msg/PoseStamped', tips[s])['pose']['position'][k]
                     for k in ('x', 'y')] for s in sorted(tips)])
    np.testing.assert_allclose(got[:, 0], offline.result.x[:, -1], rtol=0, atol=TOL_M)
    np.testing.assert_allclose(got[:, 1], offline.result.y[:, -1], rtol=0, atol=TOL_M)
    directions = offline.directions
    assert np.any(directions != directions[0])     # loading and unloading both played


def _node_counts(run):
    """Subscribe to the node's /diagnostics; return the dict its newest counts go into."""
    from diagnostic_msgs.msg import DiagnosticArray
    counts = {}

    def store(msg):
        for status in msg.status:
            counts.update({f'{status.name.rsplit(": ", 1)[-1]} {kv.key}': kv.value
                           for kv in status.values})
    run.node.create_subscription(DiagnosticArray, '/diagnostics', store, 10)
    return counts


def _answer_counts(counts):
    """Return the node's (accepted, rejected, published, failed, newer-input-waiting) totals."""
    waiting = [v for k, v in counts.items() if k.endswith('(newer input waiting)')]
    return tuple(int(v) for v in [counts.get(k, -1) for k in (
        'input accepted', 'input rejected', 'solver published', 'solver failed')] +
        (waiting or [-1]))


def _all_answered(counts, tips):
    """Return True if each input the node accepted was answered (``tips`` of them) or passed."""
    accepted, rejected, published, failed, waiting = _answer_counts(counts)
    return rejected == failed == 0 and published == tips and accepted == published + waiting


def test_bad_input_is_one_line(capsys):
    """A missing bag or a bad option: exit 1, one line, no traceback."""
    from softarm_model.cli import main
    for args, fragment in [(['/no/such/bag'], 'no bag at'),
                           ([BAG, '--rate', '0'], '--rate must be > 0'),
                           ([BAG, '--max-messages', '0'], '--max-messages must be >= 1'),
                           ([os.path.join(ROOT, 'config', 'softarm.yaml')], 'softarm.yaml')]:
        assert main(['play', *args]) == 1
        err = capsys.readouterr().err
        assert fragment in err and 'Traceback' not in err
        assert len(err.strip().splitlines()) == 1, err


def test_wait_gives_up_and_plays_without_a_subscriber():
    """Nobody listening: one note on stderr after --wait, then it plays anyway."""
    started = time.monotonic()
    proc = _play(BAG, '--topic', f'/nobody_{os.getpid()}', '--max-messages', '20',
                 '--rate', '10', '--wait', '0.2')
    assert proc.returncode == 0, proc.stderr
    assert 'no subscriber' in proc.stderr and 'played 20 tension messages' in proc.stdout
    assert time.monotonic() - started < 30


def test_loop_keeps_one_time_line_and_stops_on_ctrl_c():
    """--loop: pass k is stamped k bag lengths later, so stamps keep increasing; SIGINT ends."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    topic = f'/loop_{os.getpid()}'
    got = []
    node.create_subscription(JointState, topic, got.append, 1000)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'softarm_model.cli', 'play', BAG, '--topic', topic, '--loop',
         '--max-messages', '10', '--rate', '20'],
        env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(got) < 35 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert proc.returncode == 0 and 'Traceback' not in err, err
    assert 'passes' in out
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got])
    assert len(stamps) >= 35 and np.all(np.diff(stamps) > 0)
    recorded = np.array(played_stamps(10))
    period = int(np.median(np.diff(recorded)))
    for k in range(3):      # pass k: the recorded stamps + k (bag span + one period)
        first = np.flatnonzero(stamps == recorded[0] + k * (recorded[-1] - recorded[0] + period))
        assert first.size == 1
        np.testing.assert_array_equal(
            stamps[first[0]:first[0] + 10] - k * (recorded[-1] - recorded[0] + period),
            recorded)
    efforts = [list(m.effort) for m in got[:10]]
    assert efforts == [list(cdr.decode('sensor_msgs/msg/JointState', p)['effort'])
                       for p in read_bag(BAG).topics[TENSIONS].payloads[:10]]


def played_stamps(count):
    """Return the header stamps [ns] of the bag's first ``count`` tension messages."""
    return [cdr.header_stamp_ns(p) for p in read_bag(BAG).topics[TENSIONS].payloads[:count]]
