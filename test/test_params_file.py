"""The ROS 2 params YAML: one file for the node and every CLI tool."""
import copy
import os
import random

import numpy as np
import pytest
from softarm_model.model import (ArmParams, from_ros_parameters, load_params, save_params, solve,
                                 StiffnessLaw, to_ros_parameters)
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config', 'softarm.yaml')


def test_shipped_file_holds_the_paper_defaults():
    """config/softarm.yaml loads to exactly the paper's I-Support module."""
    assert load_params(CONFIG) == ArmParams()


def test_round_trip(tmp_path):
    """Save then load returns equal params, laws and effects included."""
    params = ArmParams(mu=0.12, payload_mass=0.02, base_tilt=-0.1, ei_scale=1.3,
                       ei=StiffnessLaw((0.002, 0.03), (0.5, 9.0)),
                       ae=StiffnessLaw((50.0,)), nodes=61)
    path = tmp_path / 'p.yaml'
    save_params(params, path, extra={'tendon_names': ['a', 'b']})
    assert load_params(path) == params
    assert 'tendon_names' in path.read_text()


def test_namespaced_and_wildcard_keys(tmp_path):
    """'/**/softarm_shape' and '/**' sections are read too (needed under a namespace)."""
    path = tmp_path / 'p.yaml'
    path.write_text('/**/softarm_shape:\n  ros__parameters:\n    mu: 0.2\n    nodes: 21\n')
    assert load_params(path) == ArmParams(mu=0.2, nodes=21)
    path.write_text('/**:\n  ros__parameters:\n    length: 0.2\n')
    assert load_params(path).length == 0.2


@pytest.mark.parametrize('text,fragment', [
    ('softarm_shape:\n  ros__parameters:\n    length: -1.0\n', 'length'),
    ('softarm_shape:\n  ros__parameters:\n    nodes: 7.0\n', 'nodes'),
    ('softarm_shape:\n  ros__parameters:\n    ei:\n      coefficients: []\n', 'ei'),
    ('other_node:\n  ros__parameters:\n    length: 0.1\n', 'softarm_shape'),
    ('softarm_shape: [1, 2\n', 'YAML'),
])
def test_bad_files_name_the_problem(tmp_path, text, fragment):
    """A bad value, a missing section or broken YAML gives a ValueError that says which."""
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=fragment):
        load_params(path)


def test_missing_file():
    """A missing file is a clear ValueError, not a traceback from deep inside."""
    with pytest.raises(ValueError, match='cannot read'):
        load_params('/nonexistent/softarm.yaml')


def test_flat_parameters_round_trip():
    """The flat ROS parameter dict (the node's view) maps back to the same params."""
    params = ArmParams(mu=0.05, gravity=(9.7, 0.3))
    assert from_ros_parameters(to_ros_parameters(params)) == params


def test_mutated_files_fail_only_with_one_line_value_errors(tmp_path):
    """Random damage to the shipped 3-D files: a one-line ValueError, or params that solve."""
    root = os.path.dirname(CONFIG)
    bases = [yaml.safe_load(open(os.path.join(root, name), encoding='utf-8'))
             for name in ('soromox.yaml', 'i_support_3t.yaml', 'softarm.yaml')]
    values = [None, 9.81, -1, 0, 1e300, float('nan'), 'x', '1e-10', [], [1], [1, 2],
              [1, 2, 3], {'x': 1}, True, [None], [[1]], {'a': {'b': 1}}, 'inf', 10 ** 30]
    rng = random.Random(11)

    def keys(tree, path=()):
        for key, value in tree.items():
            yield path + (key,)
            if isinstance(value, dict):
                yield from keys(value, path + (key,))

    for case in range(300):
        doc = copy.deepcopy(rng.choice(bases))
        tree = doc['/**/softarm_shape']['ros__parameters']
        for _ in range(rng.randint(1, 3)):
            path = rng.choice(list(keys(tree)))
            node = tree
            for key in path[:-1]:
                node = node[key]
            roll = rng.random()
            if roll < 0.7:
                node[path[-1]] = copy.deepcopy(rng.choice(values))
            elif roll < 0.85:
                del node[path[-1]]
            else:
                node[path[-1] + 'x'] = copy.deepcopy(rng.choice(values))
        path = tmp_path / f'{case}.yaml'
        path.write_text(yaml.safe_dump(doc))
        try:
            params = load_params(path)
        except ValueError as err:
            assert '\n' not in str(err)
            continue
        result = solve(params, [2.0] * len(params.tendon_names))
        assert result.ok or np.isnan(result.x).all()
