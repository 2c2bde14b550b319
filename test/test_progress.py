"""The one-line progress status: on a terminal only, never with --quiet, cleared on output."""
import io
import os
import pty
import re
import subprocess
import sys
import time

from softarm_model.commands.common import Progress, stage

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _terminal():
    """Return (reader fd, text stream writing to a pseudo-terminal)."""
    master, slave = pty.openpty()
    return master, os.fdopen(slave, 'w', buffering=1)


def _drain(fd):
    chunks = []
    os.set_blocking(fd, False)
    while True:
        try:
            chunk = os.read(fd, 65536)
        except (BlockingIOError, OSError):
            break
        if not chunk:
            break
        chunks.append(chunk)
    return b''.join(chunks).decode()


def _run(quiet, stream, monkeypatch, seconds=(1.3, 0.7)):
    monkeypatch.setattr(sys, 'stderr', stream)
    monkeypatch.setattr(sys, 'stdout', stream)
    with Progress('calibrate', quiet=quiet, after_s=0.2):
        stage('fitting EI and AE')
        time.sleep(seconds[0])
        print('result line')
        time.sleep(seconds[1])
    stream.flush()


def test_status_line_on_a_terminal_shows_stage_and_is_cleared_before_output(monkeypatch):
    """The line names command, stage, elapsed time; printing clears it first; exit clears."""
    master, stream = _terminal()
    _run(False, stream, monkeypatch)
    out = _drain(master)
    assert '\rsoftarm calibrate: fitting EI and AE (1 s)' in out
    before, after = out.split('result line')
    assert re.search(r'\(1 s\)\r +\r$', before)          # cleared before the output
    assert '(2 s)' in after and re.search(r'\(2 s\)\r +\r$', after)  # and at the end


def test_silent_with_quiet_or_without_a_terminal(monkeypatch):
    """--quiet, or a pipe/file as stderr: no status at all, output unchanged."""
    master, stream = _terminal()
    _run(True, stream, monkeypatch, (0.8, 0.0))
    assert _drain(master).replace('\r\n', '\n') == 'result line\n'
    pipe = io.StringIO()
    _run(False, pipe, monkeypatch, (0.8, 0.0))
    assert pipe.getvalue() == 'result line\n'


def test_quiet_also_silences_a_command_s_own_progress_bar(monkeypatch):
    """With --quiet, stderr reports no terminal, so tqdm bars (replay) stay off."""
    master, stream = _terminal()
    monkeypatch.setattr(sys, 'stderr', stream)
    with Progress('replay', quiet=True, draw=False):
        assert not sys.stderr.isatty()
    with Progress('replay', quiet=False, draw=False):
        assert sys.stderr.isatty()


def test_softarm_play_shows_its_progress_on_a_terminal():
    """End to end: `softarm play` with stderr on a pseudo-terminal draws its status line."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'softarm_model.cli', 'play', os.path.join(ROOT, 'bags', 'table1'),
         '--topic', f'/progress_{os.getpid()}', '--wait', '0', '--rate', '5'],
        stdout=subprocess.PIPE, stderr=slave, cwd=ROOT,
        env=dict(os.environ, ROS_DOMAIN_ID=str(40 + os.getpid() % 40),
                 ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    os.close(slave)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0
    assert b'played 88 tension messages' in out
    assert '\rsoftarm play: pass 1, ' in _drain(master)
