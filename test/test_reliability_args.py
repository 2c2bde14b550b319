"""
Reliability, round 2, items 9-11: arguments refused in one line, pipes, SIGTERM, paths.

Each bad argument exits 1 with one line ``softarm CMD: error: ...`` on stderr before any work
(no rclpy, no solve); a closed stdout ends a command quietly; SIGTERM before rclpy.init
stops shape_node with exit 0; no test or script names a path of one machine.
"""
import os
import re
import signal
import subprocess
import time

from installed import executable
from node_helpers import ros_env
import pytest
from softarm_model.cli import build_parser, main
from softarm_model.commands.common import finite_float
from softarm_model.names import topic_name_problem

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOFTARM = executable('softarm')
SHAPE_NODE = executable('shape_node')
BAG = os.path.join(ROOT, 'bags', 'sweep_friction')
THREE = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
# Each command's required arguments; its options are checked before they are used.
REQUIRED = {'replay': ['BAG'], 'discover': ['BAG'], 'calibrate': ['BAG'], 'play': ['BAG'],
            'workspace': ['--out', 'ws.png'], 'inverse': ['--x', '0.1', '--y', '0']}


def _softarm(*args, timeout=120):
    return subprocess.run([SOFTARM, *args], env=ros_env(), capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _one_line_error(done, command, words):
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, (done.returncode, done.stderr)
    assert lines[0].startswith(f'softarm {command}: error: ') and words in lines[0], lines
    assert 'Traceback' not in done.stderr


# --- item 9: play --topic and --wait, workspace --lines and figure, solve --t1 ----------

@pytest.mark.parametrize('args, words', [
    (['--topic', 'bad topic!!'], "--topic 'bad topic!!' is not a ROS topic name"),
    (['--topic', ''], "--topic '' is not a ROS topic name: it is empty"),
    (['--topic', '/a//b'], 'has //'),
    (['--topic', '/softarm/'], 'ends with /'),
    (['--topic', '/softarm/2nd'], 'token starting with a digit'),
    (['--wait', 'nan'], '--wait must be a finite number, got nan'),
    (['--wait', '-1'], '--wait must be >= 0'),
    (['--duration', 'inf'], '--duration must be a finite number'),
])
def test_play_refuses_bad_arguments_before_rclpy(args, words):
    """A bad --topic (InvalidTopicNameException before), --wait or --duration: one line."""
    _one_line_error(_softarm('play', BAG, '--wait', '0', *args), 'play', words)


@pytest.mark.parametrize('name', [
    '/softarm/tendon_tensions', 'tensions', '~/tensions', '~', '/a_1/b2', '{node}/in', 'x',
    '', ' ', 'bad topic!!', 'a/', '//a', '/a//b', '1a', '/a/1b', 'a~', '{', 'a{b}',
    '{node', 'a-b', 'a.b', '/ä',
])
def test_topic_rule_agrees_with_rcl(name):
    """The pure check accepts exactly what rclpy expands and validates (for node /x)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name
    try:
        validate_topic_name(name)
        validate_full_topic_name(expand_topic_name(name, 'x', '/'))
        valid = True
    except (InvalidTopicNameException, ValueError, RuntimeError):
        valid = False
    assert (topic_name_problem(name) is None) == valid, topic_name_problem(name)


def test_workspace_lines_are_bounded_and_the_bound_is_in_help(tmp_path):
    """--lines 100000000 ran without end; now refused, the limit stated in --help."""
    from softarm_model.commands.workspace import MAX_LINES
    assert f'3 to {MAX_LINES}' in ' '.join(_softarm('workspace', '--help').stdout.split())
    png = tmp_path / 'ws.png'
    done = _softarm('workspace', '--out', str(png), '--lines', '100000000', timeout=60)
    _one_line_error(done, 'workspace', f'--lines must be 3 to {MAX_LINES}')
    assert not png.exists()


def test_workspace_prints_the_figure_it_wrote(tmp_path):
    """--out without .png: the path printed after 'figure' is the PNG on disk."""
    done = _softarm('workspace', '--out', str(tmp_path / 'fig'), '--lines', '11')
    assert done.returncode == 0, done.stderr
    figure = done.stdout.strip().rsplit('figure ', 1)[1]
    with open(figure, 'rb') as stream:
        assert stream.read(8) == b'\x89PNG\r\n\x1a\n'


def test_solve_t1_on_a_three_tendon_file_is_refused():
    """--t1 alone no longer sets tendon_2 and tendon_3 to 0 without a word."""
    done = _softarm('solve', '--t1', '3', '--params', THREE)
    _one_line_error(done, 'solve', 'tendon_1, tendon_2, tendon_3')
    assert '--tensions' in done.stderr


def _float_options():
    """Yield (command, option, nargs) for every float option of every subcommand."""
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    for name, command in commands.items():
        for action in command._actions:
            if action.type in (float, finite_float):
                yield name, action.option_strings[0], action.nargs, action.type


FLOAT_OPTIONS = list(_float_options())


def test_every_float_option_uses_the_finite_type():
    """No float option of any subcommand takes nan or inf unchecked."""
    assert len(FLOAT_OPTIONS) > 30
    assert [o[:2] for o in FLOAT_OPTIONS if o[3] is not finite_float] == []


@pytest.mark.parametrize('command, option, nargs, kind', FLOAT_OPTIONS)
def test_every_float_option_refuses_nan_and_inf(capsys, tmp_path, command, option, nargs,
                                                kind):
    """Fuzz-ish: nan, inf and -inf to each float option; refused before the command runs."""
    required = [str(tmp_path / 'none') if a == 'BAG' else a for a in REQUIRED.get(command, [])]
    for value in ('nan', 'inf', '-inf'):
        given = [option, *[value] * nargs] if isinstance(nargs, int) else [f'{option}={value}']
        if value.startswith('-') and isinstance(nargs, int):
            continue        # argparse takes -inf for an option there
        assert main([command, *required, *given]) == 1, (option, value)
        err = capsys.readouterr().err
        assert err == f'softarm {command}: error: {option} must be a finite number, got ' \
                      f'{float(value)}\n', err


# --- item 10: a closed stdout, SIGTERM before rclpy.init ------------------------------

@pytest.mark.parametrize('args', [
    [SHAPE_NODE, '--help'], [SOFTARM, '--help'], [SOFTARM, 'simulate', '--help'],
    [SOFTARM, 'solve', '--t1', '5', '--json'],
])
def test_a_closed_stdout_ends_quietly(args):
    """``| head`` that has gone: no BrokenPipeError traceback, no message, exit 0 or 1."""
    read, write = os.pipe()
    os.close(read)          # the reader left before the first write
    try:
        done = subprocess.run(args, stdout=write, stderr=subprocess.PIPE, text=True,
                              env=ros_env(), timeout=120)
    finally:
        os.close(write)
    assert done.stderr == '' and done.returncode in (0, 1), (done.returncode, done.stderr)


def test_help_through_head_has_no_traceback():
    """The shell pipeline of the issue, as a user types it."""
    for command in (f'{SHAPE_NODE} --help', f'{SOFTARM} --help'):
        done = subprocess.run(f'{command} | head -1', shell=True, capture_output=True,
                              text=True, env=ros_env(), timeout=120)
        assert done.stdout.startswith('usage: ') and done.stderr == '', done.stderr


def _sigterm_caught(pid):
    with open(f'/proc/{pid}/status', encoding='utf-8') as stream:
        mask = next(line for line in stream if line.startswith('SigCgt:')).split()[1]
    return bool(int(mask, 16) & 1 << (signal.SIGTERM - 1))


def _rclpy_loaded(pid):
    with open(f'/proc/{pid}/maps', encoding='utf-8') as stream:
        return '_rclpy_pybind11' in stream.read()


def _handler_before_rclpy(proc):
    """Return True once SIGTERM is caught while rclpy is not loaded yet; False if it never is."""
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        if _sigterm_caught(proc.pid):       # then: rclpy, loaded after, not there yet
            return not _rclpy_loaded(proc.pid)
        time.sleep(0.0005)
    return False


@pytest.mark.skipif(not os.path.isdir('/proc/self'), reason='reads /proc/PID/status')
@pytest.mark.parametrize('delay_s', [0.0, 0.002, 0.01, 0.05])
def test_sigterm_before_rclpy_init_exits_0(delay_s):
    """SIGTERM a few ms into the imports (long before rclpy.init): exit 0, nothing printed."""
    proc = subprocess.Popen([SHAPE_NODE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ros_env())
    try:
        early = _handler_before_rclpy(proc)
        time.sleep(delay_s)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert early, 'SIGTERM is handled only once rclpy is loaded'
    assert proc.returncode == 0 and 'Traceback' not in err, (proc.returncode, err)


# --- item 11: no absolute path of one machine -------------------------------------------

MACHINE_PATH = re.compile(r"""['"](/(work|home|Users|root|mnt|srv|media)/[^'"]*)['"]""")


def test_tests_and_scripts_name_no_machine_path():
    """Shared data is found relative to the repository (test/shared_data.py), never by /work."""
    found = []
    for folder in ('test', 'scripts', 'benchmarks', 'examples', 'launch'):
        for top, _, files in os.walk(os.path.join(ROOT, folder)):
            for name in files:
                if name.endswith(('.py', '.sh', '.xml', '.yaml')) or name in ('demo', 'test'):
                    path = os.path.join(top, name)
                    with open(path, encoding='utf-8', errors='replace') as stream:
                        found += [f'{os.path.relpath(path, ROOT)}: {m.group(1)}'
                                  for m in MACHINE_PATH.finditer(stream.read())]
    assert found == []
