"""
The documentation runs as written, and points only inside the repository.

A fenced ``bash`` block in README.md or docs/*.md preceded by the line ``<!-- runnable -->``
is run, as one bash script with ``set -e``, in a scratch directory that links the
repository's bags/, config/ and .venv (so relative paths and ``source .venv/bin/activate``
work and outputs land in the scratch out/). Mark only commands that finish in seconds.

The commands are the installed ones (installed.py): in a venv the venv's, in a colcon
workspace those of install/softarm_model/lib/softarm_model/, where a stand-in .venv
(``bin/activate`` puts them on PATH) replaces the venv the workspace does not have.
"""
import glob
import os
import re
import subprocess
import sys

from installed import executable
from node_helpers import ros_env
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MARKER = '<!-- runnable -->'
DOCS = ['README.md', 'bags/README.md'] + sorted(
    os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, 'docs', '*.md')))
LINKED = ('bags', 'config', 'docs', 'launch', 'rviz', 'foxglove')


def runnable_blocks():
    """Return [(doc, line number, script)] of every marked block."""
    found = []
    for doc in DOCS:
        with open(os.path.join(ROOT, doc), encoding='utf-8') as stream:
            lines = stream.read().splitlines()
        for i, line in enumerate(lines):
            if line.strip() != MARKER:
                continue
            fence = lines[i + 1].strip() if i + 1 < len(lines) else ''
            assert fence in ('```bash', '```sh'), f'{doc}:{i + 1}: {MARKER} must precede ```bash'
            end = next(j for j in range(i + 2, len(lines)) if lines[j].strip() == '```')
            found.append((doc, i + 2, '\n'.join(lines[i + 2:end])))
    return found


BLOCKS = runnable_blocks()


def scratch_venv(folder):
    """
    Give ``folder`` a .venv whose bin/ holds softarm and shape_node; return that bin/.

    The running venv when the executables are its own; else (a colcon workspace, a system
    Python) a stand-in: bin/ links the installed executables, bin/activate prepends it to
    PATH. Skips when they are not installed.
    """
    exes = {name: executable(name) for name in ('softarm', 'shape_node')}
    own = os.path.dirname(sys.executable)
    if os.path.isfile(os.path.join(own, 'activate')) and all(
            os.path.dirname(path) == own for path in exes.values()):
        os.symlink(os.path.dirname(own), folder / '.venv')
        return own
    bin_dir = folder / '.venv' / 'bin'
    bin_dir.mkdir(parents=True)
    for name, path in exes.items():
        os.symlink(path, bin_dir / name)
    (bin_dir / 'activate').write_text(f'export PATH="{bin_dir}:$PATH"\n', encoding='utf-8')
    return str(bin_dir)


def test_the_docs_mark_runnable_commands():
    """README and several docs pages have runnable blocks; none runs the slow scripts."""
    docs = {doc for doc, _, _ in BLOCKS}
    assert {'README.md', 'docs/model.md', 'docs/replay.md', 'docs/ros.md'} <= docs
    for doc, line, script in BLOCKS:
        assert 'scripts/demo' not in script and 'scripts/test' not in script, (doc, line)


@pytest.mark.parametrize('doc, line, script', BLOCKS,
                         ids=[f'{d}:{n}' for d, n, _ in BLOCKS])
def test_runnable_block_runs(doc, line, script, tmp_path):
    """The block exits 0 from a scratch directory laid out like the repository."""
    for name in LINKED:
        os.symlink(os.path.join(ROOT, name), tmp_path / name)
    tools = scratch_venv(tmp_path)
    env = ros_env()
    env['PATH'] = os.pathsep.join([tools, os.path.dirname(sys.executable), env.get('PATH', '')])
    proc = subprocess.run(['bash', '-c', 'set -eo pipefail\n' + script], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'{doc}:{line}\n{script}\n{proc.stdout[-2000:]}' \
                                 f'{proc.stderr[-2000:]}'
    assert 'Traceback' not in proc.stderr


def test_links_stay_inside_the_repository():
    """Every Markdown link or image in the docs is a file of this repository (no URLs)."""
    for doc in DOCS:
        with open(os.path.join(ROOT, doc), encoding='utf-8') as stream:
            text = stream.read()
        assert '../shared' not in text and 'MODEL.md' not in text, doc
        assert 'CONTRACT.md' not in text, doc
        for target in re.findall(r'\]\(([^)\s]+)\)', text):
            assert '://' not in target, (doc, target)
            path = os.path.normpath(os.path.join(ROOT, os.path.dirname(doc),
                                                 target.split('#')[0]))
            assert path.startswith(ROOT + os.sep) and os.path.exists(path), (doc, target)
