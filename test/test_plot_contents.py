"""What the replay and discover figures draw, read from their matplotlib objects."""
import os

from matplotlib.container import ErrorbarContainer
from matplotlib.lines import Line2D
import numpy as np
import pytest

from softarm_model.cli import main
from softarm_model.plots import discover as discover_plots, has_data, replay as replay_plots, \
    STATIC_MS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TABLE1 = os.path.join(ROOT, 'bags', 'table1')
SOROMOX = os.path.join(ROOT, 'bags', 'soromox')
SOROMOX_PARAMS = os.path.join(ROOT, 'config', 'soromox.yaml')


def _figures(monkeypatch, module, argv):
    """Run ``softarm argv`` in-process; return {file name: figure} the module would save."""
    figures = {}

    def keep(fig, path, dpi):
        fig.canvas.draw()
        figures[os.path.basename(path)] = fig
        return path
    monkeypatch.setattr(module, 'save_figure', keep)
    assert main(argv) == 0
    return figures


@pytest.fixture(scope='module')
def table1_replay(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        yield _figures(mp, replay_plots, ['replay', TABLE1, '--out',
                                          str(tmp_path_factory.mktemp('t1') / 'out')])


@pytest.fixture(scope='module')
def table1_discover(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        yield _figures(mp, discover_plots, ['discover', TABLE1, '--out',
                                            str(tmp_path_factory.mktemp('d1') / 'out')])


@pytest.fixture(scope='module')
def soromox_replay(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        yield _figures(mp, replay_plots, ['replay', SOROMOX, '--params', SOROMOX_PARAMS,
                                          '--out', str(tmp_path_factory.mktemp('sx') / 'o')])


def _lines(fig):
    """Every Line2D of the figure's axes that draws data (not error-bar caps or rules)."""
    return [line for ax in fig.axes for line in ax.get_lines() if len(line.get_xdata()) > 2]


def _static_series(fig):
    """Return the error-bar series (static cases) of every axes."""
    return [c for ax in fig.axes for c in ax.containers if isinstance(c, ErrorbarContainer)]


def _assert_static(fig, cases=8):
    """Eight static cases: points >= STATIC_MS with error bars, no line through them."""
    series = _static_series(fig)
    assert series
    for container in series:
        marker = container.lines[0]
        assert marker.get_linestyle() in ('None', 'none', '')
        assert marker.get_markersize() >= STATIC_MS and marker.get_marker() not in ('', 'None')
    for line in _lines(fig):
        joined = line.get_linestyle() not in ('None', 'none', '')
        assert not (joined and len(line.get_xdata()) == cases), line.get_label()


def _assert_legends_have_data(fig):
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        handles, labels = ax.get_legend_handles_labels()
        shown = [t.get_text() for t in legend.get_texts()]
        for handle, label in zip(handles, labels):
            if label in shown:
                assert has_data(handle), label


@pytest.mark.parametrize('name', ['tip_trajectory.png', 'tip_error_time.png',
                                  'tip_error_tension.png'])
def test_table1_replay_draws_eight_points(table1_replay, name):
    fig = table1_replay[name]
    _assert_static(fig)
    _assert_legends_have_data(fig)


def test_no_unloading_entry_without_unloading_data(table1_replay, table1_discover):
    for fig in (table1_replay['tip_error_tension.png'],
                table1_discover['residual_vs_tension.png']):
        texts = [t.get_text() for ax in fig.axes if ax.get_legend()
                 for t in ax.get_legend().get_texts()]
        assert texts and not any('unloading' in t for t in texts)


@pytest.mark.parametrize('name', ['residual_vs_tension.png', 'tip_traces.png',
                                  'diagnostics.png'])
def test_table1_discover_draws_eight_points(table1_discover, name):
    fig = table1_discover[name]
    _assert_static(fig)
    _assert_legends_have_data(fig)


def test_baseline_and_after_stay_apart(table1_discover):
    """Equal predictions drawn over each other: different markers (or dashes), both seen."""
    for fig in (table1_discover['tip_traces.png'], table1_discover['diagnostics.png']):
        for ax in fig.axes:
            styles = {}
            for handle, label in zip(*ax.get_legend_handles_labels()):
                line = handle.lines[0] if isinstance(handle, ErrorbarContainer) else handle
                styles[label] = (line.get_marker(), line.get_linestyle(),
                                 line.get_markerfacecolor() == 'none')
            if 'baseline' in styles and 'after' in styles:
                assert styles['baseline'] != styles['after']


def test_soromox_trajectory_has_two_projections_in_mm(soromox_replay):
    fig = soromox_replay['tip_trajectory.png']
    assert len(fig.axes) == 2
    xlabels = [ax.get_xlabel() for ax in fig.axes]
    assert xlabels[0].startswith('y [mm] (softarm_base') and \
        xlabels[1].startswith('z [mm] (softarm_base')
    assert all(ax.get_ylabel().startswith('x [mm] (softarm_base') for ax in fig.axes)
    # The tendons are +-60 deg from +y: neither axis is a tendon's direction.
    assert not any('toward tendon' in label for label in xlabels)
    assert 'tendon_1 pulls toward -z' in xlabels[1] and 'tendon_2' in xlabels[1]
    _assert_static(fig)
    z = np.concatenate([c.lines[0].get_xdata() for c in fig.axes[1].containers
                        if isinstance(c, ErrorbarContainer)])
    assert np.ptp(z) > 200                              # mm: the arm swings +-150 mm in z


def test_planar_trajectory_names_the_tendon_it_points_to(table1_replay):
    fig = table1_replay['tip_trajectory.png']
    assert len(fig.axes) == 1
    assert 'toward tendon_1' in fig.axes[0].get_xlabel()
    assert not any(isinstance(line, Line2D) and line.get_linestyle() == '-'
                   for line in _lines(fig))
