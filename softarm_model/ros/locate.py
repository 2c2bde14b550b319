"""Find the package's installed executables: the ament index first, then Python's bin, PATH."""
import os
import shutil
import sys

PACKAGE = 'softarm_model'


def package_prefix():
    """Return the install prefix of softarm_model from the ament index, or None."""
    try:
        from ament_index_python.packages import get_package_prefix
        return get_package_prefix(PACKAGE)
    except (ImportError, LookupError, OSError, ValueError):
        return None     # no ament_index_python, AMENT_PREFIX_PATH unset, or not indexed


def find_executable(name='shape_node'):
    """
    Return the path of one of this package's executables (``shape_node``, ``softarm``).

    Looked for, in order: ``<prefix>/lib/softarm_model/<name>`` of the ament index (a
    colcon workspace, where ``ros2 run`` looks), next to the running Python (a venv or
    pip install), then PATH. None if none has it.
    """
    prefix = package_prefix()
    if prefix is not None:
        candidate = os.path.join(prefix, 'lib', PACKAGE, name)
        if os.path.isfile(candidate) and os.access(candidate, os.X_OK):
            return candidate
    return shutil.which(name, path=os.path.dirname(sys.executable)) or shutil.which(name)
