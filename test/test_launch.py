"""
The launch files, the RViz config and the Foxglove layout: syntax, names, files.

There is no ``ros2 launch`` (nor launch / launch_ros) on PyPI, so the launch files cannot be
run here: the XML is parsed, the Python file compiled and read as a syntax tree, and both
are checked to start the same executables with the same arguments, remaps and files.
"""
import ast
import json
import os
import re
import xml.etree.ElementTree as ElementTree

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PREFIX = '/softarm'
OUTPUTS = {'shape': 'Path', 'tip_pose': 'Pose', 'shape_markers': 'MarkerArray'}


def _read(*parts):
    with open(os.path.join(ROOT, *parts), encoding='utf-8') as stream:
        return stream.read()


def _xml_launch():
    """Return (args {name: default}, nodes [{pkg, exec, name, namespace, args, params}])."""
    root = ElementTree.fromstring(_read('launch', 'shape.launch.xml'))
    assert root.tag == 'launch'
    args = {a.get('name'): a.get('default') for a in root.findall('arg')}
    nodes = [{'pkg': n.get('pkg'), 'exec': n.get('exec'), 'name': n.get('name'),
              'namespace': n.get('namespace'),
              'args': re.findall(r'\$\([^)]*\)|\S+', n.get('args') or ''),
              'params': [p.get('from') or f"{p.get('name')}={p.get('value')}"
                         for p in n.findall('param')],
              'remaps': {r.get('from'): r.get('to') for r in n.findall('remap')}}
             for n in root.findall('node')]
    return args, nodes


def _py_launch():
    """Compile shape.launch.py; return its Node(...) and DeclareLaunchArgument(...) calls."""
    source = _read('launch', 'shape.launch.py')
    compile(source, 'shape.launch.py', 'exec')
    tree = ast.parse(source)
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    calls = {'Node': [], 'DeclareLaunchArgument': []}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) in calls:
            calls[node.func.id].append(node)
    return calls, source


def _keyword(call, name):
    value = next(k.value for k in call.keywords if k.arg == name)
    try:
        return ast.literal_eval(value)
    except ValueError:
        return ast.unparse(value)


def test_xml_launch_starts_the_node_in_its_namespace_with_a_static_transform():
    """Node shape_node as softarm_shape in /softarm, params file, sim time; tf."""
    args, nodes = _xml_launch()
    assert args['params_file'] == '$(find-pkg-share softarm_model)/config/softarm.yaml'
    assert args['namespace'] == PREFIX and args['parent_frame'] == 'world'
    assert args['use_sim_time'] == 'false'
    shape, tf = nodes
    assert (shape['pkg'], shape['exec'], shape['name'], shape['namespace']) == \
        ('softarm_model', 'shape_node', 'softarm_shape', '$(var namespace)')
    assert shape['params'] == ['$(var params_file)', 'use_sim_time=$(var use_sim_time)']
    assert shape['remaps'] == {}                # every interface in the namespace
    assert (tf['pkg'], tf['exec']) == ('tf2_ros', 'static_transform_publisher')
    assert tf['args'] == ['--frame-id', '$(var parent_frame)', '--child-frame-id',
                          'softarm_base', '--pitch', '1.5708']


def test_python_launch_matches_the_xml():
    """The Python launch file declares the same arguments and starts the same nodes."""
    calls, source = _py_launch()
    args, nodes = _xml_launch()
    declared = {ast.literal_eval(c.args[0]) for c in calls['DeclareLaunchArgument']}
    assert declared == set(args)
    assert "'config', 'softarm.yaml'" in source and "FindPackageShare('softarm_model')" in source
    py_nodes = [(_keyword(c, 'package'), _keyword(c, 'executable'), _keyword(c, 'name'))
                for c in calls['Node']]
    assert py_nodes == [(n['pkg'], n['exec'], n['name']) for n in nodes]
    assert _keyword(calls['Node'][0], 'namespace') == 'namespace'
    assert _keyword(calls['Node'][0], 'parameters') == "[params_file, {'use_sim_time': sim_time}]"
    assert not any(k.arg == 'remappings' for k in calls['Node'][0].keywords)
    tf_args = _keyword(calls['Node'][1], 'arguments')
    assert tf_args.replace("'", '').replace('[', '').replace(']', '').split(', ') == \
        ['--frame-id', 'parent', '--child-frame-id', 'softarm_base', '--pitch', '1.5708']


def test_every_referenced_executable_and_file_exists():
    """shape_node is a console script, tf2_ros an exec_depend, the params file is shipped."""
    _, nodes = _xml_launch()
    setup = _read('setup.py')
    package = ElementTree.fromstring(_read('package.xml'))
    depends = {e.text for e in package if e.tag == 'exec_depend'}
    for node in nodes:
        if node['pkg'] == 'softarm_model':
            assert f"'{node['exec']} = softarm_model." in setup
        else:
            assert node['pkg'] in depends
    assert {'ros2launch', 'launch_ros'} <= depends
    assert os.path.isfile(os.path.join(ROOT, 'config', 'softarm.yaml'))
    for folder in ('config', 'launch', 'rviz', 'foxglove'):       # installed to share/
        assert f"_tree('{folder}')" in setup


def test_rviz_config_shows_path_pose_and_markers_in_softarm_base():
    """The RViz config parses; its displays name the node's topics under /softarm."""
    config = yaml.safe_load(_read('rviz', 'softarm.rviz'))
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'softarm_base'
    shown = {d['Class'].rsplit('/', 1)[1]: d.get('Topic', {}).get('Value')
             for d in manager['Displays']}
    for topic, display in OUTPUTS.items():
        assert shown[display] == f'{PREFIX}/{topic}'
    reliability = {d['Topic']['Reliability Policy'] for d in manager['Displays']
                   if 'Topic' in d}
    assert reliability == {'Reliable'}          # the node's outputs are reliable


def test_foxglove_layout_shows_the_same_topics_in_softarm_base():
    """The Foxglove layout parses; its 3D panel follows softarm_base and shows the outputs."""
    layout = json.loads(_read('foxglove', 'softarm_layout.json'))
    panels = layout['configById']
    three_d = next(v for k, v in panels.items() if k.startswith('3D!'))
    assert three_d['followTf'] == 'softarm_base'
    for topic in OUTPUTS:
        assert three_d['topics'][f'{PREFIX}/{topic}']['visible']
    placed = json.dumps(layout['layout'])
    assert all(f'"{panel}"' in placed for panel in panels)
    plotted = [p['value'] for v in panels.values() for p in v.get('paths', [])]
    assert f'{PREFIX}/tendon_tensions.effort[0]' in plotted
