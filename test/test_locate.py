"""shape_node and softarm are found through the ament index first, then the venv and PATH."""
import os
import sys

from softarm_model.ros.locate import find_executable, package_prefix


def _workspace(tmp_path, names=('shape_node', 'softarm')):
    """Make an install prefix as colcon lays it out: index marker and lib/softarm_model/."""
    prefix = tmp_path / 'install' / 'softarm_model'
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'softarm_model').write_text('')
    lib = prefix / 'lib' / 'softarm_model'
    lib.mkdir(parents=True)
    for name in names:
        (lib / name).write_text('#!/bin/sh\n')
        (lib / name).chmod(0o755)
    return prefix


def test_the_ament_index_wins(tmp_path, monkeypatch):
    """With the package in AMENT_PREFIX_PATH, its lib/softarm_model/ executables are used."""
    prefix = _workspace(tmp_path)
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path / "elsewhere"}{os.pathsep}{prefix}')
    assert package_prefix() == str(prefix)
    for name in ('shape_node', 'softarm'):
        assert find_executable(name) == str(prefix / 'lib' / 'softarm_model' / name)


def _tool(folder, name):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text('#!/bin/sh\n')
    (folder / name).chmod(0o755)
    return str(folder / name)


def test_fallback_next_to_python_then_path(tmp_path, monkeypatch):
    """Not in the index (or not executable there): next to the running Python, then PATH."""
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert package_prefix() is None
    python = os.path.basename(sys.executable)
    on_path = _tool(tmp_path / 'bin', python)
    monkeypatch.setenv('PATH', str(tmp_path / 'bin'))
    assert find_executable(python) == os.path.join(os.path.dirname(sys.executable), python)
    tool = _tool(tmp_path / 'bin', 'softarm_fake_tool')
    assert find_executable('softarm_fake_tool') == tool != on_path
    prefix = _workspace(tmp_path, names=())
    (prefix / 'lib' / 'softarm_model' / 'softarm_fake_tool').write_text('not executable')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert find_executable('softarm_fake_tool') == tool
    assert find_executable('no_such_tool') is None
