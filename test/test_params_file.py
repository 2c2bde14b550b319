"""The ROS 2 params YAML: one file for the node and every CLI tool."""
import os

import pytest

from softarm_model.model import (ArmParams, from_ros_parameters, load_params, save_params,
                                 StiffnessLaw, to_ros_parameters)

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
