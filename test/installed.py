"""
The package's executables as the tests run them: the installed tree, or a skip that says why.

``executable(name)`` is ``softarm_model.ros.locate.find_executable``: the colcon install
space (``install/softarm_model/lib/softarm_model/``, through the ament index) first, then
beside the running Python (a venv), then PATH. When none has it, the calling test module is
skipped with the reason, instead of failing on a missing file.
"""
import sys

import pytest
from softarm_model.ros.locate import find_executable


def executable(name):
    """Return the path of the installed ``name`` (``softarm``, ``shape_node``), or skip."""
    path = find_executable(name)
    if path is None:
        pytest.skip(f'{name} is not installed: not in lib/softarm_model/ of a sourced colcon '
                    f'install space (AMENT_PREFIX_PATH), not beside {sys.executable}, not on '
                    'PATH (build the workspace, or run scripts/setup_env.sh)',
                    allow_module_level=True)
    return path
