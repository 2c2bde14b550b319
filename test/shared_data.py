"""
The project's shared folder beside the repository (``<repo>/../shared``), found from here.

A clone without it skips the tests that read it (``needs``), naming what is missing.
"""
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(os.path.dirname(ROOT), 'shared')
SOROMOX_DATA = os.path.join(SHARED, 'data', 'soromox')


def needs(path):
    """Return a skip mark for a test that reads ``path``, a file or folder under SHARED."""
    return pytest.mark.skipif(not os.path.exists(path),
                              reason=f'{os.path.relpath(path, os.path.dirname(ROOT))} is not '
                                     f'beside the repository')
