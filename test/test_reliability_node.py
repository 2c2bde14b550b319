"""Issue 9: the node never dies on rejected input followed by a failed solve (real topics)."""
import subprocess

from installed import executable
from node_helpers import assert_tip, CONFIG, expected, Harness, joint_state, ros_env, values
import pytest
from softarm_model.ros.node import main as node_main, params_file_problem


RELIABLE = {'diagnostics_period': 0.2, 'qos.input.reliability': 'reliable',
            'qos.input.depth': 100}


@pytest.fixture
def harness():
    """Yield a Harness factory; close every harness made."""
    made = []

    def make(**kwargs):
        made.append(Harness(**kwargs))
        return made[-1]

    yield make
    for h in made:
        h.close()


def test_rejected_input_then_failed_solve_does_not_kill_the_node(harness):
    # Before: a warning and an error from one call site -> rclpy ValueError in the callback.
    h = harness(overrides=RELIABLE)
    params = h.params()
    h.send(joint_state((float('nan'), 0.0), h.now_ns()))
    h.send(joint_state((1e300, 0.0), h.now_ns()))
    h.wait_diagnostics(lambda d: values(d['input'])['received'] == '2' and
                       values(d['solver'])['failed'] == '1')
    for tensions in ((2.0, 0.0), (0.0, 4.0)):
        tip, _ = h.solve_one(tensions)
        assert_tip(tip, expected(params, tensions))
    h.send(joint_state((float('inf'), 0.0), h.now_ns()))      # and again, both severities
    h.send(joint_state((1e300, 1.0), h.now_ns()))
    tip, _ = h.solve_one((3.0, 0.0))
    assert_tip(tip, expected(params, (3.0, 0.0)))


def test_shipped_config_noisy_slack_tendon_then_live_max_iterations_1(harness):
    # max_iterations 1 cannot solve the current input cold: refused (issue 21, item 5),
    # naming the input; the node keeps its values and answers.
    h = harness(cli_args=['--ros-args', '--params-file', CONFIG],
                overrides=RELIABLE)
    params = h.params()
    tip, _ = h.solve_one((5.0, 0.0))
    assert_tip(tip, expected(params, (5.0, 0.0)))
    h.send(joint_state((5.0, -0.8), h.now_ns()))     # beyond the noise tolerance: rejected
    result, = h.set_parameters(max_iterations=1)
    assert not result.successful and '[5.0, 0.0] N does not solve' in result.reason
    assert h.node.get_parameter('max_iterations').value == 30
    tip, _ = h.solve_one((7.0, 0.0))
    assert_tip(tip, expected(params, (7.0, 0.0)))


def test_far_future_stamp_is_rejected_and_good_inputs_go_on(harness):
    # Before: the future stamp was answered, then 49 good inputs rejected as stamp_backwards.
    h = harness(overrides=RELIABLE)
    params = h.params()
    h.solve_one((1.0, 0.0))
    h.send(joint_state((2.0, 0.0), h.now_ns() + 10 ** 15))      # 11.6 days ahead
    for k in range(5):
        tensions = (3.0 + k, 0.0)
        tip, _ = h.solve_one(tensions)
        assert_tip(tip, expected(params, tensions))
    diag = h.wait_diagnostics(lambda d: values(d['input'])['received'] == '7')
    got = values(diag['input'])
    assert got['rejected stamp_future'] == '1' and got['rejected stamp_backwards'] == '0'
    assert got['accepted'] == '6' and got['time resets'] == '0'


def test_a_jumping_time_line_is_reanchored_without_rejecting_good_data(harness):
    h = harness(overrides=RELIABLE)
    params = h.params()
    now = h.now_ns()
    h.solve_one((1.0, 0.0), now)
    for k, tensions in enumerate(((2.0, 0.0), (2.5, 0.0), (3.0, 0.0))):   # restarted clock
        tip, _ = h.solve_one(tensions, now - 3600 * 10 ** 9 + k * 10 ** 7)
        assert_tip(tip, expected(params, tensions))
    h.send(joint_state((4.0, 0.0), now - 3600 * 10 ** 9 + 10 ** 7 - 1000))   # jitter: rejected
    tip, _ = h.solve_one((5.0, 0.0), now - 3600 * 10 ** 9 + 10 ** 8)
    assert_tip(tip, expected(params, (5.0, 0.0)))
    diag = h.wait_diagnostics(lambda d: values(d['input'])['received'] == '6')
    got = values(diag['input'])
    assert got['time resets'] == '1' and got['rejected stamp_backwards'] == '1'
    assert got['accepted'] == '5'


BAD_PARAMS_FILES = {
    'syntax': ('softarm_shape:\n  ros__parameters:\n    length: [\n', 'not valid YAML'),
    'list': ('- softarm_shape\n- 1\n', 'must map node names'),
    'no_value': ('softarm_shape:\n  ros__parameters:\n    length:\n', 'length has no value'),
    'empty': ('', 'is empty'),
    'other_node': ('other:\n  ros__parameters:\n    length: 0.2\n', 'section'),
    'other_namespace': ('/ns/softarm_shape:\n  ros__parameters:\n    length: 0.2\n',
                        'section'),
    'out_of_range': ('softarm_shape:\n  ros__parameters:\n    length: -1.0\n', 'length'),
}


@pytest.mark.parametrize('kind', sorted(BAD_PARAMS_FILES))
def test_bad_params_file_is_one_line_before_rclpy_parses_it(tmp_path, capsys, kind):
    text, words = BAD_PARAMS_FILES[kind]
    path = tmp_path / f'{kind}.yaml'
    path.write_text(text, encoding='utf-8')
    assert node_main(['shape_node', '--ros-args', '--params-file', str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and str(path) in err, err
    assert err.startswith('[ERROR] [softarm_shape]: invalid configuration: ')


def test_params_file_problem_accepts_what_rclpy_applies(tmp_path):
    path = tmp_path / 'ns.yaml'
    path.write_text(BAD_PARAMS_FILES['other_namespace'][0], encoding='utf-8')
    args = ['--ros-args', '-r', '__ns:=/ns', '--params-file', str(path)]
    assert params_file_problem(args) == ''
    assert params_file_problem(['--ros-args', '--params-file', CONFIG]) == ''
    assert params_file_problem(['--ros-args', '-r', '__node:=other', '--params-file',
                                str(path)]) != ''


def test_installed_node_prints_no_traceback_for_a_bad_params_file(tmp_path):
    path = tmp_path / 'list.yaml'
    path.write_text('- a\n- b\n', encoding='utf-8')
    exe = executable('shape_node')
    done = subprocess.run([exe, '--ros-args', '--params-file', str(path)], env=ros_env(),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert 'Traceback' not in done.stderr and 'RCLError' not in done.stderr
    assert done.stderr.strip().splitlines() == [
        f'[ERROR] [softarm_shape]: invalid configuration: params file {path} must map node '
        f'names to ros__parameters']
