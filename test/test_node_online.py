"""
The live loop of ``shape_node`` (issue 23), the installed node as its own process.

A 60 s planar recording from ``softarm simulate --drift ei_scale=1.0:1.15 --profile
controller`` is played to the node (tensions and tracker poses, stamps as recorded, shifted
into the past, at twice the recorded rate) with ``online.parameters: [ei_scale]``; the
estimate moves to the truth, ``~/residual`` and ``tip_pose_cov`` are finite, ``~/save_params``
writes a params file ``load_params`` reads, ``~/reset_online`` returns the prior, bad
tracker poses are counted by reason and leave the estimate, and every tension is answered.
Waits are generous: the machine is shared and loaded.
"""
import os
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from node_helpers import CONFIG, joint_state, Probe, qos, ros_env, stop_process, \
    unique_namespace, values
import numpy as np
import pytest
from softarm_model.bag import read_recording
from softarm_model.cli import main
from softarm_model.files import read_yaml
from softarm_model.model import load_params
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.locate import find_executable
from softarm_model.ros.node import NODE_NAME
from softarm_model.ros.online import COV_FLOOR_M
from std_srvs.srv import Trigger
import yaml

EXE = find_executable('shape_node')
I_SUPPORT_3T = os.path.join(os.path.dirname(CONFIG), 'i_support_3t.yaml')
SPEED = 2.0             # playback rate
WAIT_S = 120.0          # startup and answers on a loaded machine


def _params_file(path, base=CONFIG, **online):
    doc = read_yaml(base, 'config')
    doc['/**/softarm_shape']['ros__parameters']['online'] = online
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def _start(config, ns):
    cmd = [EXE, '--ros-args', '--params-file', config, '-r', f'__ns:={ns}',
           '-r', f'/diagnostics:={ns}/diagnostics',
           '-r', f'/tracker/tip_pose:={ns}/tracker/tip_pose',
           '-r', f'/tracker/markers:={ns}/tracker/markers']
    return subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _pose(stamp_ns, xyz, frame='softarm_base'):
    msg = PoseStamped()
    msg.header = ros_convert.header(ros_convert.stamp_from_ns(stamp_ns), frame)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
    msg.pose.orientation.w = 1.0
    return msg


class _Run:
    """The node process and this test's probe: publishers, subscriptions, service clients."""

    def __init__(self, config, names=('tendon_1', 'tendon_2')):
        self.ns = unique_namespace()
        self.names = tuple(names)
        self.probe = Probe()
        node, ns = self.probe.node, self.ns
        self.tips, self.residuals, self.covs, self.params, self.diags = [], [], [], [], []
        node.create_subscription(PoseStamped, f'{ns}/tip_pose', self.tips.append,
                                 qos(True, 100000))
        node.create_subscription(PoseArray, f'{ns}/{NODE_NAME}/residual',
                                 self.residuals.append, qos(True, 100000))
        node.create_subscription(PoseWithCovarianceStamped, f'{ns}/tip_pose_cov',
                                 self.covs.append, qos(True, 100000))
        node.create_subscription(DiagnosticStatus, f'{ns}/{NODE_NAME}/online_params',
                                 self.params.append, qos(True, 100000))
        node.create_subscription(DiagnosticArray, f'{ns}/diagnostics', self._on_diag, 100)
        self.tension_pub = node.create_publisher(type(joint_state((0, 0), 0)),
                                                 f'{ns}/tendon_tensions', qos(True, 100))
        self.tracker_pub = node.create_publisher(PoseStamped, f'{ns}/tracker/tip_pose',
                                                 qos(True, 100))
        self.save = node.create_client(Trigger, f'{ns}/{NODE_NAME}/save_params')
        self.reset = node.create_client(Trigger, f'{ns}/{NODE_NAME}/reset_online')
        self.proc = _start(config, ns)

    def _on_diag(self, msg):
        mine = f'{self.ns}/{NODE_NAME}: '
        statuses = {s.name[len(mine):]: s for s in msg.status if s.name.startswith(mine)}
        if statuses:
            self.diags.append(statuses)

    def spin_until(self, predicate, timeout=WAIT_S):
        self.probe.spin_until(predicate, self.proc, timeout)

    def answer(self, tensions, stamp_ns):
        """Publish one tension input and wait for its tip pose (resent if it was lost)."""
        want = ros_convert.stamp_from_ns(stamp_ns)
        deadline = time.monotonic() + WAIT_S
        while not any(m.header.stamp == want for m in self.tips[-20:]):
            assert self.proc.poll() is None and time.monotonic() < deadline, 'no tip pose'
            self.tension_pub.publish(joint_state(tensions, stamp_ns, self.names))
            self._spin(want, 5.0)

    def _spin(self, want, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not any(m.header.stamp == want for m in self.tips[-20:]):
            self.probe.executor.spin_once(timeout_sec=0.02)

    def call(self, client):
        self.spin_until(client.service_is_ready)
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done)
        return future.result()

    def diagnostics(self, predicate):
        start = len(self.diags)
        self.spin_until(lambda: any(predicate(d) for d in self.diags[start:]))
        return next(d for d in self.diags[start:] if predicate(d))

    def close(self):
        out, err = stop_process(self.proc)
        self.probe.close()
        return out, err


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    """Simulate the 60 s drifting recording through the CLI; return it read from its bag."""
    bag = tmp_path_factory.mktemp('online') / 'bag'
    assert main(['simulate', '--profile', 'controller', '--duration', '60', '--drift',
                 'ei_scale=1.0:1.15', '--out', str(bag)]) == 0
    return read_recording(str(bag))[0]


def _play(run, recording, start_ns):
    """Play tensions and tracker poses merged by stamp at SPEED, stamps shifted by start."""
    t0 = recording.start
    events = sorted([(t, 0, i) for i, t in enumerate(recording.tension_stamps)] +
                    [(t, 1, i) for i, t in enumerate(recording.tracker_stamps)])
    began = time.monotonic()
    for t, kind, i in events:
        stamp_ns = start_ns + int(round((t - t0) * 1e9))
        while time.monotonic() - began < (t - t0) / SPEED:
            run.probe.executor.spin_once(timeout_sec=0.0)
            time.sleep(0.001)
        if kind == 0:
            run.tension_pub.publish(joint_state(recording.tensions[i], stamp_ns, run.names))
        else:
            run.tracker_pub.publish(_pose(stamp_ns, recording.tip[i]))
    return start_ns + int(round((recording.tension_stamps[-1] - t0) * 1e9))


def _settle(run, quiet_s=3.0):
    """Spin until no ~/online_params came for ``quiet_s`` (the node worked its inputs off)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        count, end = len(run.params), time.monotonic() + quiet_s
        while time.monotonic() < end:
            run.probe.executor.spin_once(timeout_sec=0.05)
        if len(run.params) == count:
            return
        assert time.monotonic() < deadline, 'the estimates never settled'


def _estimate(status):
    kv = values(status)
    return float(kv['ei_scale']), float(kv['ei_scale.sigma']), kv['frozen']


def test_tracks_drift_serves_covariance_saves_resets_and_rejects_bad_poses(
        recording, tmp_path):
    """(a) tracking, covariance, save and reset; (b) bad poses; (d) no silence."""
    assert EXE and os.path.exists(EXE), 'shape_node is installed'
    saved = tmp_path / 'online_params.yaml'
    run = _Run(_params_file(tmp_path / 'p.yaml', parameters=['ei_scale'],
                            save_path=str(saved)))
    try:
        clock = run.probe.node.get_clock()
        stamp = clock.now().nanoseconds - int(70e9)
        run.answer(recording.tensions[0], stamp)         # started, matched, warm
        last = _play(run, recording, stamp + int(1e9))
        run.spin_until(lambda: len(run.params) > 100 and len(run.covs) > 5)
        _settle(run)
        # (a) the estimate moved from 1.0 toward the truth's final value
        truth = 1.15
        value, sigma, frozen = _estimate(run.params[-1])
        assert frozen == 'false'
        assert abs(value - truth) < max(3 * sigma, 0.02 * truth), (value, sigma)
        for msg in run.residuals[-50:]:
            assert msg.header.frame_id == 'softarm_base'
            assert np.all(np.isfinite([msg.poses[0].position.x, msg.poses[0].position.y,
                                       msg.poses[0].position.z]))
        residual = np.array([[m.poses[0].position.x, m.poses[0].position.y]
                             for m in run.residuals[-200:]])
        assert np.sqrt(np.mean(np.sum(residual ** 2, axis=1))) < 3e-3
        cov = np.array(run.covs[-1].pose.covariance).reshape(6, 6)
        assert np.all(np.isfinite(cov)) and np.all(np.linalg.eigvalsh(cov[:3, :3]) > 0)
        assert cov[2, 2] >= COV_FLOOR_M ** 2 and np.isfinite(run.covs[-1].pose.pose.position.x)
        # ~/save_params: a params file load_params reads, with the published estimate
        response = run.call(run.save)
        assert response.success and response.message == str(saved)
        value, _, _ = _estimate(run.params[-1])
        assert abs(load_params(str(saved)).ei_scale - value) < 1e-5 * value
        # ~/reset_online: back to the prior
        assert run.call(run.reset).success
        status = run.diagnostics(lambda d: 'online' in d and
                                 values(d['online']).get('ei_scale') == '1')
        assert values(status['online'])['frozen'] == 'False'
        assert run.call(run.save).success and load_params(str(saved)).ei_scale == 1.0
        # (b) bad poses: another frame, NaN, far away; counted, the estimate untouched
        tip = recording.tip[-1]
        stamp = last
        for k, (frame, xyz) in enumerate([('world', tip), ('softarm_base', [np.nan] * 3),
                                          ('softarm_base', tip + [0.08, -0.08, 0.0])] * 3):
            stamp += int(10e6)
            run.answer(recording.tensions[-1], stamp)
            run.tracker_pub.publish(_pose(stamp, xyz, frame))
            run.probe.executor.spin_once(timeout_sec=0.05)
        stamp += int(10e6)
        run.answer(recording.tensions[-1], stamp)       # covers the last pose
        status = run.diagnostics(lambda d: 'tracker' in d and all(
            int(values(d['tracker'])[f'rejected {r}']) >= 1
            for r in ('frame', 'non_finite', 'spike')))
        assert values(status['online'])['ei_scale'] == '1'
        # (d) the estimator on: every tension is answered with a tip pose
        for k in range(30):
            stamp += int(20e6)
            run.tracker_pub.publish(_pose(stamp - int(5e6), recording.tip[-1]))
            run.answer(recording.tensions[-1 - k], stamp)
    finally:
        out, err = run.close()
    assert 'Traceback' not in err, err


def test_tracks_drift_on_a_three_tendon_arm(tmp_path):
    """The 3-D model in the loop: ei_scale 1.0 -> 1.15 on the 3-tendon I-Support arm."""
    bag = tmp_path / 'bag3'
    assert main(['simulate', '--params', I_SUPPORT_3T, '--profile', 'controller',
                 '--duration', '40', '--drift', 'ei_scale=1.0:1.15', '--out', str(bag)]) == 0
    names = load_params(I_SUPPORT_3T).tendon_names
    recording = read_recording(str(bag), tendon_names=names)[0]
    run = _Run(_params_file(tmp_path / 'p3.yaml', base=I_SUPPORT_3T, parameters=['ei_scale']),
               names=names)
    try:
        stamp = run.probe.node.get_clock().now().nanoseconds - int(50e9)
        run.answer(recording.tensions[0], stamp)
        _play(run, recording, stamp + int(1e9))
        run.spin_until(lambda: len(run.params) > 100)
        _settle(run)
        value, sigma, frozen = _estimate(run.params[-1])
        assert frozen == 'false'
        assert abs(value - 1.15) < max(3 * sigma, 0.02 * 1.15), (value, sigma)
        residual = np.array([[m.poses[0].position.x, m.poses[0].position.y,
                              m.poses[0].position.z] for m in run.residuals[-200:]])
        assert np.sqrt(np.mean(np.sum(residual ** 2, axis=1))) < 3e-3
        assert abs(residual[:, 2]).max() > 0.0         # the 3-D arm's z is measured
    finally:
        out, err = run.close()
    assert 'Traceback' not in err, err


def test_unknown_online_parameter_exits_with_one_line(tmp_path):
    """(c) online.parameters: [nonsense] in the params file: one line naming the valid."""
    config = _params_file(tmp_path / 'bad.yaml', parameters=['nonsense'])
    proc = subprocess.run([EXE, '--ros-args', '--params-file', config], env=ros_env(),
                          capture_output=True, text=True, timeout=WAIT_S)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert 'nonsense' in lines[0] and 'ei_scale' in lines[0] and 'valid' in lines[0]
    assert 'Traceback' not in proc.stderr
