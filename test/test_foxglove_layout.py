"""The Foxglove layout plots the tip's z and every tendon of the 3-tendon arm."""
import json
import os

from softarm_model.model import load_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYOUT = os.path.join(ROOT, 'foxglove', 'softarm_layout.json')


def _plotted():
    """Return the (value, label) of every series of every Plot panel."""
    with open(LAYOUT) as f:
        panels = json.load(f)['configById']
    return [(path['value'], path.get('label', '')) for key, panel in panels.items()
            if key.startswith('Plot!') for path in panel['paths']]


def test_layout_plots_the_tip_in_three_axes():
    values = [value for value, _ in _plotted()]
    for axis in 'xyz':
        assert f'/softarm/tip_pose.pose.position.{axis}' in values


def test_layout_plots_each_tendon_of_the_three_tendon_file():
    names = load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml')).tendon_names
    series = {label: value for value, label in _plotted()}
    for k, name in enumerate(names):
        assert series.get(name) == f'/softarm/tendon_tensions.effort[{k}]'
