"""
Reliability, round 2, items 6-8: hostile input files, where outputs may go, partial outputs.

Every command runs as a subprocess of the installed ``softarm``; a refusal is exit 1 with
one line ``softarm CMD: error: ...`` on stderr.
"""
import fcntl
import os
import resource
import signal
import stat
import subprocess
import sys

from installed import executable
import numpy as np
import pytest
from softarm_model.analysis.simulate import hold_profile, simulate
from softarm_model.bag import read_recording, write_bag, write_recording
from softarm_model.model import ArmParams

EXE = executable('softarm')
NODE = executable('shape_node')
HEADER = 'softarm_shape:\n  ros__parameters:\n'
LEVELS = np.linspace(1.4, 11.0, 10)


def _laughs(indent='      ', levels=24):
    """Return YAML lines whose aliases expand to 10**levels items (the billion laughs)."""
    lines = [f'{indent}- &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]']
    for i in range(1, levels):
        lines.append(f'{indent}- &a{i} [{", ".join([f"*a{i - 1}"] * 10)}]')
    return '\n'.join(lines) + '\n'


HOSTILE = {
    'laughs': (HEADER + '    ei:\n      coefficients:\n' + _laughs(), 'aliases'),
    'deep': (HEADER + '    length: ' + '[' * 50000 + '\n', 'nested deeper than'),
}


def softarm(*args, timeout=120, limit=None):
    """Run ``softarm ARGS``; ``limit``: RLIMIT_FSIZE [bytes] (writes beyond it fail: EFBIG)."""
    def file_size_limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=file_size_limit if limit else None)


def one_line_error(run, command, words):
    """Assert exit 1 and one ``softarm COMMAND: error:`` line holding ``words``."""
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 1, run.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith(f'softarm {command}: error: '), lines[:5]
    assert words in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """Return a SYNTHETIC bag of holds that calibrate, replay and discover accept."""
    stamps, tensions = hold_profile(LEVELS, hold_s=1.5, ramp_s=0.5)
    recording = simulate(ArmParams(), stamps, tensions, seed=1, start_time=1000.0)
    return write_recording(recording, str(tmp_path_factory.mktemp('bags') / 'bag'))


def _snapshot(directory):
    return {name: open(os.path.join(directory, name), 'rb').read()
            for name in sorted(os.listdir(directory))}


def _partials(directory):
    return [name for name in os.listdir(directory) if name.startswith('.partial-')]


# --- item 6: hostile YAML ---------------------------------------------------------------

@pytest.mark.parametrize('kind', sorted(HOSTILE))
def test_hostile_params_file_is_refused_quickly_in_one_line(tmp_path, kind):
    """Aliases and deep nesting: one line at once, not a memory blow-up or a traceback."""
    text, words = HOSTILE[kind]
    path = tmp_path / f'{kind}.yaml'
    path.write_text(text, encoding='utf-8')
    one_line_error(softarm('solve', '--t1', '1', '--params', path, timeout=60), 'solve',
                   words)


@pytest.mark.parametrize('kind', sorted(HOSTILE))
def test_node_refuses_the_hostile_file_with_the_cli_line(tmp_path, kind):
    """The shape_node reads --params-file by the same rule and says the same thing."""
    text, words = HOSTILE[kind]
    path = tmp_path / f'{kind}.yaml'
    path.write_text(text, encoding='utf-8')
    node = NODE
    done = subprocess.run([node, '--ros-args', '--params-file', str(path)],
                          capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr[-2000:]
    prefix = '[ERROR] [softarm_shape]: invalid configuration: '
    assert lines[0].startswith(prefix) and words in lines[0]
    cli = one_line_error(softarm('solve', '--t1', '1', '--params', path, timeout=60),
                         'solve', words)
    assert cli.endswith(lines[0][len(prefix):])


@pytest.mark.parametrize('kind', ['fifo', 'device'])
def test_params_that_is_not_a_regular_file_is_refused(tmp_path, kind):
    """A FIFO would block the read forever, a device would stream without end."""
    path = tmp_path / 'params.yaml'
    if kind == 'fifo':
        os.mkfifo(path)
    else:
        path = '/dev/zero'
    one_line_error(softarm('solve', '--t1', '1', '--params', path, timeout=60), 'solve',
                   'is not a regular file')


def test_bag_metadata_with_aliases_is_refused(tmp_path, bag):
    """metadata.yaml is read by the same bounded loader."""
    copy = tmp_path / 'copy'
    copy.mkdir()
    for name, data in _snapshot(bag).items():
        (copy / name.replace('bag_0', 'copy_0')).write_bytes(data)
    meta = copy / 'metadata.yaml'
    text = meta.read_text(encoding='utf-8').replace('bag_0.mcap', 'copy_0.mcap')
    meta.write_text(text + '  laughs:\n' + _laughs('    '), encoding='utf-8')
    one_line_error(softarm('replay', copy, '--out', tmp_path / 'out', '--no-plots',
                           timeout=60), 'replay', 'aliases')


# --- item 7: where outputs may go -------------------------------------------------------

def _special(tmp_path, kind):
    """Make a FIFO or a character device (like /dev/null) at tmp_path/kind; return it."""
    path = tmp_path / kind
    if kind == 'fifo':
        os.mkfifo(path)
    else:
        try:
            os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        except PermissionError:
            pytest.skip('creating a device node needs CAP_MKNOD')
    return path


@pytest.mark.parametrize('kind', ['fifo', 'device'])
def test_calibrate_force_never_replaces_a_device_or_fifo(tmp_path, bag, kind):
    path = _special(tmp_path, kind)
    mode = os.stat(path).st_mode
    one_line_error(softarm('calibrate', bag, '--out', path, '--force', '--no-plot'),
                   'calibrate', 'is not a regular file')
    assert os.stat(path).st_mode == mode


def test_calibrate_force_never_writes_into_a_bag(tmp_path, bag):
    before = _snapshot(bag)
    for out in (os.path.join(bag, 'metadata.yaml'), os.path.join(bag, 'params.yaml')):
        one_line_error(softarm('calibrate', bag, '--out', out, '--force', '--no-plot'),
                       'calibrate', 'inside the bag')
    assert _snapshot(bag) == before
    read_recording(bag)


def test_calibrate_force_replaces_only_its_own_or_an_empty_file(tmp_path, bag):
    foreign = tmp_path / 'mine.yaml'
    foreign.write_text(HEADER + '    length: 0.2\n', encoding='utf-8')
    one_line_error(softarm('calibrate', bag, '--out', foreign, '--force', '--no-plot'),
                   'calibrate', 'not written by softarm')
    assert foreign.read_text(encoding='utf-8') == HEADER + '    length: 0.2\n'
    out = tmp_path / 'params.yaml'
    out.write_text('')
    for _ in range(2):      # empty, then the file it wrote itself
        run = softarm('calibrate', bag, '--out', out, '--force', '--no-plot', '--ae-law', '2')
        assert run.returncode == 0, run.stderr
        assert '# softarm-output:' in out.read_text(encoding='utf-8')


@pytest.mark.parametrize('command', ['discover', 'replay', 'workspace', 'solve', 'simulate'])
def test_no_command_writes_inside_a_bag(tmp_path, bag, command):
    inside = os.path.join(bag, 'sub')
    args = {'discover': ['discover', bag, '--out', bag, '--no-plots'],
            'replay': ['replay', bag, '--out', inside, '--no-plots'],
            'workspace': ['workspace', '--out', os.path.join(bag, 'ws.png'), '--lines', '5'],
            'solve': ['solve', '--t1', '1', '--plot', os.path.join(bag, 'shape.png')],
            'simulate': ['simulate', '--out', inside, '--duration', '5']}[command]
    before = _snapshot(bag)
    one_line_error(softarm(*args), command, 'inside the bag')
    assert _snapshot(bag) == before


def test_simulate_replaces_only_a_bag_it_wrote(tmp_path):
    """A recorded bag (no softarm.* custom data) at --out is kept; a simulated one replaced."""
    recorded = write_bag(str(tmp_path / 'recorded'), [])
    before = _snapshot(recorded)
    one_line_error(softarm('simulate', '--out', recorded, '--duration', '5'), 'simulate',
                   'is a bag softarm did not write')
    assert _snapshot(recorded) == before
    for _ in range(2):
        assert softarm('simulate', '--out', tmp_path / 'sim', '--duration', '5').returncode == 0
    assert sorted(os.listdir(tmp_path)) == ['recorded', 'sim']


@pytest.mark.parametrize('command', ['workspace', 'solve'])
def test_a_figure_is_never_written_onto_a_device(tmp_path, command):
    path = _special(tmp_path, 'device')
    args = {'workspace': ['workspace', '--out', path, '--lines', '5'],
            'solve': ['solve', '--t1', '1', '--plot', path]}[command]
    one_line_error(softarm(*args), command, 'is not a regular file')
    assert stat.S_ISCHR(os.stat(path).st_mode)


# --- item 8: outputs whole or not at all ------------------------------------------------

def test_simulate_on_a_full_disk_leaves_no_bag(tmp_path):
    """EFBIG (RLIMIT_FSIZE) as a full disk: no truncated .mcap, no partial directory."""
    out = tmp_path / 'sim'
    one_line_error(softarm('simulate', '--out', out, '--duration', '60', limit=40000),
                   'simulate', 'File too large')
    assert os.listdir(tmp_path) == []


def test_workspace_on_a_full_disk_keeps_the_old_png(tmp_path):
    """The figure is written beside and renamed: a failed write leaves the old one whole."""
    out = tmp_path / 'ws.png'
    assert softarm('workspace', '--out', out, '--lines', '11').returncode == 0
    before = out.read_bytes()
    one_line_error(softarm('workspace', '--out', out, '--lines', '11', limit=20000),
                   'workspace', 'File too large')
    assert out.read_bytes() == before and os.listdir(tmp_path) == ['ws.png']


DIE_IN_OUTPUT_DIR = """
import os, signal, sys
from softarm_model.commands.outputs import OutputDir
with OutputDir(sys.argv[1], command='softarm replay') as out:
    with open(out.path('replay.json'), 'w') as stream:
        stream.write('{"half": ')
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_replay_removes_the_partial_of_a_killed_run(tmp_path, bag):
    out = tmp_path / 'out'
    dead = subprocess.run([sys.executable, '-c', DIE_IN_OUTPUT_DIR, str(out)], timeout=120)
    assert dead.returncode == -signal.SIGKILL and len(_partials(out)) == 1
    run = softarm('replay', bag, '--out', out, '--no-plots')
    assert run.returncode == 0, run.stderr
    assert 'a partial output of a run that did not finish' in run.stderr
    assert _partials(out) == [] and (out / 'replay.json').exists()


def test_a_partial_beside_an_output_is_removed_only_when_no_one_holds_it(tmp_path):
    stale, live = tmp_path / '.partial-sim-dead', tmp_path / '.partial-sim-live'
    stale.mkdir()
    live.mkdir()
    holder = os.open(live, os.O_RDONLY)
    try:
        fcntl.flock(holder, fcntl.LOCK_EX)
        run = softarm('simulate', '--out', tmp_path / 'sim', '--duration', '5')
        assert run.returncode == 0, run.stderr
        assert f'removed {stale}' in run.stderr and str(live) not in run.stderr
        assert sorted(_partials(tmp_path)) == [live.name]
    finally:
        os.close(holder)
    read_recording(str(tmp_path / 'sim'))
