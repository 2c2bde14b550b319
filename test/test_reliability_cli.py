"""
No tracebacks: every ``softarm`` subcommand, as a subprocess, over bad bags and bad params.

Each run must exit 1 with exactly one line on stderr, ``softarm CMD: error: ...``.
"""
from concurrent.futures import ThreadPoolExecutor
import dataclasses
import os
import subprocess

from installed import executable
import numpy as np
import pytest
from softarm_model.analysis.simulate import hold_profile, simulate
from softarm_model.bag import write_recording
from softarm_model.model import ArmParams

# Words of a Python or numpy internal error, never of a message meant for the user.
INTERNAL = ('np.str_', 'np.float64', 'NoneType', 'object is not', 'has no attribute',
            'not subscriptable', 'string indices', 'unhashable', 'invalid literal')
EXE = executable('softarm')
START = 1767225600.0

BAD_PARAMS = {
    'list.yaml': '- softarm_shape\n- 2\n',
    'gravity_scalar.yaml': 'softarm_shape:\n  ros__parameters:\n    gravity: 9.81\n',
}


def _bags(root):
    stamps, tensions = hold_profile(np.array([1.0, 5.0]), hold_s=1.0, ramp_s=0.5)
    rec = simulate(ArmParams(), stamps, tensions, seed=4, start_time=START)
    good = write_recording(rec, os.path.join(root, 'good'))
    bags = {'good': good}
    truncated = write_recording(rec, os.path.join(root, 'truncated'))
    mcap = next(os.path.join(truncated, f) for f in os.listdir(truncated)
                if f.endswith('.mcap'))
    with open(mcap, 'r+b') as stream:
        stream.truncate(os.path.getsize(mcap) * 2 // 3)
    bags['truncated'] = truncated
    bags['all_nan'] = write_recording(dataclasses.replace(
        rec, tensions=np.full_like(rec.tensions, np.nan)), os.path.join(root, 'all_nan'))
    garbage = os.path.join(root, 'garbage.mcap')
    with open(garbage, 'wb') as stream:
        stream.write(np.random.default_rng(0).bytes(5000))
    bags['garbage'] = garbage
    meta = write_recording(rec, os.path.join(root, 'bad_metadata'))
    with open(os.path.join(meta, 'metadata.yaml'), 'a', encoding='utf-8') as stream:
        stream.write('\n  files: [{path: x, message_count: many\n')
    bags['bad_metadata'] = meta
    for name, fields in (('bad_cases', {'cases': 'down'}),
                         ('null_cases', {'cases': [None, {'start_s': None}]}),
                         ('bad_arc', {'marker_arc_positions': [None]})):
        bags[name] = write_recording(dataclasses.replace(rec, metadata=fields),
                                     os.path.join(root, name))
    return bags


def _runs(tmp_path):
    root = str(tmp_path)
    bags = _bags(root)
    runs = []
    for name, bag in bags.items():
        if name == 'good':
            continue
        out = os.path.join(root, f'out_{name}')
        runs += [['replay', bag, '--out', out + '_r', '--no-plots'],
                 ['discover', bag, '--out', out + '_d', '--no-plots'],
                 ['calibrate', bag, '--out', out + '_c.yaml']]
    for name, text in BAD_PARAMS.items():
        path = os.path.join(root, name)
        with open(path, 'w', encoding='utf-8') as stream:
            stream.write(text)
        out = os.path.join(root, f'p_{name}')
        runs += [['solve', '--t1', '1', '--params', path],
                 ['replay', bags['good'], '--params', path, '--out', out + '_r', '--no-plots'],
                 ['discover', bags['good'], '--params', path, '--out', out + '_d',
                  '--no-plots'],
                 ['calibrate', bags['good'], '--params', path, '--out', out + '_c.yaml'],
                 ['simulate', '--params', path, '--duration', '2', '--out', out + '_s']]
    path = os.path.join(root, 'no_tendons.yaml')     # the bag readers' settings only
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('softarm_shape:\n  ros__parameters:\n    tendon_names: []\n')
    runs.append(['replay', bags['good'], '--params', path, '--out', path + '_r', '--no-plots'])
    return runs


def _run(args):
    done = subprocess.run([EXE, *args], capture_output=True, text=True, timeout=300,
                          stdin=subprocess.DEVNULL)
    return args, done


def test_every_subcommand_fails_in_one_line_without_traceback(tmp_path):
    runs = _runs(tmp_path)
    assert len(runs) == 32
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_run, runs))
    problems = []
    for args, done in results:
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        ok = done.returncode == 1 and 'Traceback' not in done.stderr and len(lines) == 1 \
            and lines[0].startswith(f'softarm {args[0]}: error: ') and \
            not any(word in lines[0] for word in INTERNAL)
        if not ok:
            problems.append(f'{" ".join(args)} -> {done.returncode}: {done.stderr[-600:]}')
    assert not problems, '\n'.join(problems)


def _simulate(out):
    return subprocess.Popen([EXE, 'simulate', '--duration', '2', '--out', out],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)


def _check_interrupted(proc, err):
    assert 'Traceback' not in err
    assert proc.returncode in (0, 130), (proc.returncode, err)    # never -2 (killed)
    if proc.returncode == 130:
        assert err.strip().splitlines()[-1].endswith('interrupted')


def test_ctrl_c_while_starting_prints_no_traceback(tmp_path):
    import signal
    import time
    proc = _simulate(str(tmp_path / 'sim'))
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    _check_interrupted(proc, err)


@pytest.mark.parametrize('attempt', range(3))
def test_late_ctrl_c_after_the_work_is_done_keeps_the_exit_code(tmp_path, attempt):
    """Ctrl-C from the moment the bag is written until the process is gone."""
    import signal
    import time
    out = tmp_path / 'sim'
    proc = _simulate(str(out))
    deadline = time.monotonic() + 120
    while not (out / 'metadata.yaml').exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.005)
    while proc.poll() is None:          # before: exit -2 when it landed during shutdown
        proc.send_signal(signal.SIGINT)
        time.sleep(0.002)
    _, err = proc.communicate(timeout=120)
    _check_interrupted(proc, err)
    assert (out / 'metadata.yaml').exists()
