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


def test_fallback_next_to_python_then_path(tmp_path, monkeypatch):
    """Without an index entry (or with a non-executable one) the venv's bin/ is used."""
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert package_prefix() is None
    venv = os.path.join(os.path.dirname(sys.executable), 'shape_node')
    assert find_executable('shape_node') == venv
    prefix = _workspace(tmp_path, names=())
    (prefix / 'lib' / 'softarm_model' / 'shape_node').write_text('not executable')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert find_executable('shape_node') == venv
    monkeypatch.setenv('PATH', str(prefix / 'lib' / 'softarm_model'))
    assert find_executable('no_such_tool') is None
