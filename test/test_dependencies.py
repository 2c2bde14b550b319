"""Every third-party import of the package is declared for rosdep, pip and the pins."""
import ast
import os
import re
import sys
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# import name -> (rosdep key or None, pip distribution). None: no rosdep key; the README's
# workspace pip line installs it.
DECLARED = {
    'numpy': ('python3-numpy', 'numpy'),
    'scipy': ('python3-scipy', 'scipy'),
    'yaml': ('python3-yaml', 'PyYAML'),
    'numba': ('python3-numba', 'numba'),
    'matplotlib': ('python3-matplotlib', 'matplotlib'),
    'tqdm': ('python3-tqdm', 'tqdm'),
    'mcap': (None, 'mcap'),
    'zstandard': (None, 'zstandard'),
    'lz4': (None, 'lz4'),
    'rclpy': ('rclpy', 'ros-jazzy-rclpy'),
    'builtin_interfaces': ('builtin_interfaces', 'ros-jazzy-rclpy'),
    'rcl_interfaces': ('rcl_interfaces', 'ros-jazzy-rclpy'),
    'ament_index_python': ('ament_index_python', 'ros-jazzy-ament-index-python'),
    'std_msgs': ('std_msgs', 'ros-jazzy-common-interfaces'),
    'sensor_msgs': ('sensor_msgs', 'ros-jazzy-common-interfaces'),
    'geometry_msgs': ('geometry_msgs', 'ros-jazzy-common-interfaces'),
    'nav_msgs': ('nav_msgs', 'ros-jazzy-common-interfaces'),
    'visualization_msgs': ('visualization_msgs', 'ros-jazzy-common-interfaces'),
    'diagnostic_msgs': ('diagnostic_msgs', 'ros-jazzy-common-interfaces'),
    'std_srvs': ('std_srvs', 'ros-jazzy-common-interfaces'),
    'rosgraph_msgs': ('rosgraph_msgs', 'ros-jazzy-rclpy'),
    # Optional (ros/tf.py imports it if there), not on PyPI: scripts/make_tf2_msgs.py builds it.
    'tf2_msgs': ('tf2_msgs', None),
}


def third_party_imports():
    """Return {top-level module: first file importing it} over softarm_model/."""
    found = {}
    for folder, _, files in os.walk(os.path.join(ROOT, 'softarm_model')):
        for name in sorted(files):
            if not name.endswith('.py'):
                continue
            path = os.path.join(folder, name)
            with open(path, encoding='utf-8') as stream:
                tree = ast.parse(stream.read(), path)
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    modules = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    modules = [node.module]
                else:
                    continue
                for module in modules:
                    top = module.split('.')[0]
                    if top not in sys.stdlib_module_names and top != 'softarm_model':
                        found.setdefault(top, os.path.relpath(path, ROOT))
    return found


def package_xml_depends():
    """Return the exec_depend / depend keys of package.xml."""
    root = ElementTree.parse(os.path.join(ROOT, 'package.xml')).getroot()
    return {e.text.strip() for e in root if e.tag in ('exec_depend', 'depend')}


def install_requires():
    """Return the distribution names setup.py requires (parsed, not run)."""
    with open(os.path.join(ROOT, 'setup.py'), encoding='utf-8') as stream:
        tree = ast.parse(stream.read())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'install_requires':
            return {re.split(r'[\[<>=!~ ]', ast.literal_eval(e))[0].lower()
                    for e in node.value.elts}
    raise AssertionError('setup.py has no install_requires')


def pins():
    """Return {distribution: version} pinned in requirements.txt."""
    out = {}
    with open(os.path.join(ROOT, 'requirements.txt'), encoding='utf-8') as stream:
        for line in stream:
            line = line.split('#')[0].strip()
            if line:
                name, version = line.split('==')
                out[re.split(r'\[', name)[0].lower()] = version
    return out


def test_every_import_is_known():
    """No third-party import is missing from the table above (add it there and declare it)."""
    unknown = {m: f for m, f in third_party_imports().items() if m not in DECLARED}
    assert not unknown, f'undeclared third-party imports: {unknown}'
    assert {'numpy', 'numba', 'rclpy', 'mcap', 'tqdm', 'matplotlib'} <= \
        set(third_party_imports())


def test_declared_in_package_xml_setup_py_and_pinned():
    """Each import has its rosdep key in package.xml, its pip name in setup.py and a pin."""
    used = third_party_imports()
    xml, requires, pinned = package_xml_depends(), install_requires(), pins()
    for module in used:
        key, dist = DECLARED[module]
        if key is not None:
            assert key in xml, f'{module} ({used[module]}): exec_depend {key} missing'
        if dist is None:
            continue                # no pip distribution: built at set-up
        assert dist.lower() in requires, f'{module}: {dist} missing from install_requires'
        assert re.fullmatch(r'[0-9][0-9a-z.]*', pinned.get(dist.lower(), '')), \
            f'{module}: {dist} not pinned (==) in requirements.txt'


def test_pip_only_dependencies_are_in_the_readme_workspace_line():
    """Imports without a rosdep key appear, pinned, in the README's workspace pip line."""
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as stream:
        lines = [line for line in stream if line.startswith('pip install')]
    pinned = pins()
    for module in third_party_imports():
        key, dist = DECLARED[module]
        if key is None:
            want = f'{dist}=={pinned[dist.lower()]}'
            assert any(want in line for line in lines), f'README pip line lacks {want}'


def test_python_requirement_matches_the_pins():
    """python_requires and the README state the highest floor of the pinned packages."""
    from importlib.metadata import metadata
    floors, pinned = {}, pins()
    for dist in ('numpy', 'scipy', 'matplotlib', 'zstandard', 'numba', 'mcap', 'tqdm'):
        if metadata(dist)['Version'] != pinned[dist]:
            continue            # not the pinned release (e.g. a distribution's package)
        spec = metadata(dist)['Requires-Python'] or ''
        match = re.search(r'>=\s*3\.(\d+)', spec)
        floors[dist] = int(match.group(1)) if match else 0
    if not floors:
        pytest.skip('none of the pinned releases is installed')
    floor = f'3.{max(floors.values())}'
    with open(os.path.join(ROOT, 'setup.py'), encoding='utf-8') as stream:
        assert f"python_requires='>={floor}'" in stream.read(), floors
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as stream:
        readme = stream.read()
    assert f'Python >= {floor}' in readme, floors


# Layers, bottom up: no module imports from a layer above its own (STYLE.md).
LAYERS = {'model': 0, 'bag': 1, 'analysis': 1, 'plots': 2, 'ros': 2, 'commands': 3}


def _package_imports(path):
    with open(path, encoding='utf-8') as stream:
        tree = ast.parse(stream.read())
    for node in ast.walk(tree):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ''] if isinstance(node, ast.ImportFrom) else []
        for name in names:
            parts = name.split('.')
            if parts[0] == 'softarm_model' and len(parts) > 1:
                yield parts[1]


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for layer, rank in LAYERS.items():
        for folder, _, files in os.walk(os.path.join(ROOT, 'softarm_model', layer)):
            for name in (f for f in files if f.endswith('.py')):
                path = os.path.join(folder, name)
                upward += [f'{os.path.relpath(path, ROOT)} imports {target}'
                           for target in _package_imports(path)
                           if LAYERS.get(target, -1) > rank]
    assert upward == []
