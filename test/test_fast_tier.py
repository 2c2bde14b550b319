"""
The fast tier (``pytest --fast``, test/conftest.py) still covers every softarm_model module.

A module is covered when a test file of the tier imports it, directly or through the
modules it imports (package ``__init__`` files, test helpers such as node_helpers.py, and
imports inside functions count), or runs it: ``-m softarm_model.X``, the ``softarm`` and
``shape_node`` executables, and ``softarm SUBCOMMAND`` (a subcommand name in a file that
reaches the CLI). Read from the sources (ast); the files of the tier are those that
``pytest --fast --collect-only`` collects (a few seconds).
"""
import ast
import functools
import glob
import os
import subprocess
import sys

from conftest import SLOW_FILES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TEST = os.path.join(ROOT, 'test')
PACKAGE = 'softarm_model'
EXECUTABLES = {'softarm': 'softarm_model.cli', 'shape_node': 'softarm_model.ros.node'}


def package_modules():
    """Return {module name: path} of every .py file under softarm_model/."""
    found = {}
    for path in glob.glob(os.path.join(ROOT, PACKAGE, '**', '*.py'), recursive=True):
        parts = os.path.relpath(path, ROOT)[:-3].split(os.sep)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        found['.'.join(parts)] = path
    return found


MODULES = package_modules()
SUBCOMMANDS = {os.path.basename(p)[:-3] for p in glob.glob(
    os.path.join(ROOT, PACKAGE, 'commands', '*.py'))} - {'__init__', 'common'}


def _with_parents(name):
    """Return ``name`` and its parent packages that are modules of the package."""
    parts = name.split('.')
    return {'.'.join(parts[:i]) for i in range(1, len(parts) + 1)} & set(MODULES)


def _imported(node, package):
    """Return the module names an Import / ImportFrom node names (relative ones resolved)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ''
    if node.level:
        anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
        base = '.'.join(anchor + ([base] if base else []))
    return [base] + [f'{base}.{alias.name}' for alias in node.names]


@functools.lru_cache(maxsize=None)
def direct(path, package=''):
    """Return the package modules and the test helpers the file at ``path`` names directly."""
    with open(path, encoding='utf-8') as stream:
        tree = ast.parse(stream.read(), path)
    names, strings = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update(_imported(node, package))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            strings.add(node.value)
    modules = set()
    for name in names | strings:
        modules |= _with_parents(EXECUTABLES.get(name, name))
    helpers = {n for n in names if os.path.isfile(os.path.join(TEST, n + '.py'))}
    return frozenset(modules), frozenset(helpers), frozenset(strings & SUBCOMMANDS)


def closure(test_file):
    """Return the package modules ``test_file`` imports or runs, directly or indirectly."""
    seen, todo, commands = set(), [], set()
    files, pending = set(), [os.path.join(TEST, test_file)]
    while pending:                       # the test file and the helpers it imports
        path = pending.pop()
        if path in files:
            continue
        files.add(path)
        modules, helpers, subcommands = direct(path)
        todo += modules
        commands |= subcommands
        pending += [os.path.join(TEST, h + '.py') for h in helpers]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = MODULES[name]
        package = name if path.endswith('__init__.py') else name.rsplit('.', 1)[0]
        todo += direct(path, package)[0]
        if name == 'softarm_model.cli':
            todo += [f'softarm_model.commands.{c}' for c in commands]
    return seen


def collected_fast_files():
    """Return the test files ``pytest --fast --collect-only`` collects from test/."""
    proc = subprocess.run([sys.executable, '-m', 'pytest', '--fast', '--collect-only', '-q',
                           '-p', 'no:cacheprovider', 'test'],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return sorted({os.path.basename(line.split('::')[0])
                   for line in proc.stdout.splitlines() if '::' in line})


def test_slow_files_exist():
    """SLOW_FILES (test/conftest.py) names only existing test files."""
    missing = sorted(f for f in SLOW_FILES if not os.path.isfile(os.path.join(TEST, f)))
    assert not missing, f'SLOW_FILES in test/conftest.py names missing files: {missing}'


def test_the_fast_tier_covers_every_module():
    """--fast leaves out exactly SLOW_FILES; every softarm_model module is still covered."""
    files = collected_fast_files()
    assert files and not set(files) & SLOW_FILES, files
    assert len(files) > len(SLOW_FILES) and 'test_fast_tier.py' in files
    covered = set().union(*(closure(f) for f in files))
    missing = sorted(set(MODULES) - covered)
    assert not missing, ('no test file of the fast tier imports or runs these modules; move '
                         'a test that does out of SLOW_FILES (test/conftest.py) or add one: '
                         f'{missing}')


def test_the_analysis_follows_imports_and_runs():
    """The reading above finds indirect imports, helpers, executables and subcommands."""
    assert 'softarm_model.model._kernel' in closure('test_model.py')
    assert 'softarm_model.ros.node' in closure('test_node.py')   # through node_helpers
    assert 'softarm_model.ros.node' in closure('test_locate.py')  # 'shape_node'
    assert 'softarm_model.commands.solve' in closure('test_cli_solve.py')  # -m, 'solve'
    assert 'softarm_model.cli' not in closure('test_cdr.py')
