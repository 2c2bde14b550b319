"""The 3-D workspace for any tendon count: 2 (SoRoMoX, a surface), 3 and 4 tendons."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from softarm_model.model import load_params, solve
from softarm_model.model.inverse import TensionBounds
from softarm_model.model.workspace import MAX_POINTS, sample_count, workspace, workspace3d
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOROMOX = os.path.join(ROOT, 'config', 'soromox.yaml')
I_SUPPORT = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
# SoRoMoX solves every tension pair up to 8 N (higher, both tendons: a bend too tight).
SOLVABLE = TensionBounds((0.0, 0.0), (8.0, 8.0))


def _tips_of_real_solves(ws, params):
    """Assert every solved sample's tip is solve() at its tensions (1e-9 m)."""
    flat = ws.tensions.reshape(-1, ws.tensions.shape[-1])
    points = ws.points.reshape(-1, 3)
    back = solve(params, flat)
    ok = np.isfinite(points).all(axis=1)
    assert ok.sum() > 0.8 * ok.size
    np.testing.assert_array_equal(ok, back.ok)
    np.testing.assert_allclose(points[ok], back.tip[ok, :3], rtol=0, atol=1e-9)


def _covers(ws, params, tensions):
    """Assert the tips of ``tensions`` lie within the sampling spacing of the samples."""
    result = solve(params, tensions)
    assert result.ok.all()
    assert (ws.distance(result.tip[:, :3]) <= ws.spacing).all()


@pytest.fixture(scope='module')
def soromox():
    return load_params(SOROMOX)


@pytest.fixture(scope='module')
def four(tmp_path_factory):
    """Return the I-Support module with four tendons, 90 deg apart."""
    doc = yaml.safe_load(open(I_SUPPORT))
    tendons = doc['/**/softarm_shape']['ros__parameters']['tendons']
    tendons['names'] = [f'tendon_{k}' for k in range(1, 5)]
    for k in range(4):
        tendons[f'tendon_{k + 1}'] = {'angle': k * np.pi / 2, 'offset': 0.03, 'anchor': 0.15}
    path = tmp_path_factory.mktemp('four') / 'i_support_4t.yaml'
    path.write_text(yaml.safe_dump(doc))
    return load_params(str(path))


def test_two_tendons_give_one_surface_of_real_solves(soromox):
    ws = workspace(soromox, bounds=SOLVABLE)
    assert ws.whole_box and ws.points.shape == (1, 21, 21, 3) and ws.unsolved == ''
    _tips_of_real_solves(ws, soromox)
    assert np.ptp(ws.points[..., 2]) > 0.1           # the arm sweeps z, not only x-y


def test_two_tendons_surface_covers_random_tensions(soromox):
    ws = workspace(soromox, bounds=SOLVABLE)
    rng = np.random.default_rng(3)
    _covers(ws, soromox, rng.uniform(0.0, 8.0, (40, 2)))


def test_default_bounds_blank_only_what_the_solver_cannot_resolve(soromox):
    """0 .. 11 N: both tendons high bend too tight for 41 nodes; the rest is drawn."""
    ws = workspace3d(soromox, samples=11)
    _tips_of_real_solves(ws, soromox)
    assert not ws.solved.all() and 'too tight' in ws.unsolved
    assert np.isfinite(ws.spacing) and np.isfinite(ws.distance(np.zeros(3)))


def test_four_tendons_sample_the_eight_faces(four):
    ws = workspace3d(four, samples=7)
    assert not ws.whole_box and ws.points.shape == (8, 7, 7, 7, 3)
    lo, hi = ws.bounds.lower, ws.bounds.upper
    for f, grid in enumerate(ws.tensions):
        k, end = divmod(f, 2)
        assert (grid[..., k] == (hi if end else lo)[k]).all()
    _tips_of_real_solves(ws, four)
    rng = np.random.default_rng(4)
    tensions = rng.uniform(lo, hi, (30, 4))
    tensions[np.arange(30), rng.integers(0, 4, 30)] = hi[0]     # a point on a face
    _covers(ws, four, tensions)


def test_three_tendons_keep_their_faces():
    """The 3-tendon layout: faces tendon 1 min, max, 2 min, ...; the others on an ij grid."""
    params = load_params(I_SUPPORT)
    ws = workspace3d(params, samples=5)
    assert ws.points.shape == (6, 5, 5, 3)
    frac = np.linspace(0.0, 11.0, 5)
    np.testing.assert_array_equal(ws.tensions[3, :, :, 1], 11.0)
    np.testing.assert_array_equal(ws.tensions[3, :, 0, 0], frac)
    np.testing.assert_array_equal(ws.tensions[3, 0, :, 2], frac)


def test_the_sample_count_is_bounded(four):
    assert sample_count(4, 21) <= MAX_POINTS < sample_count(4, 24)
    with pytest.raises(ValueError, match=f'more than {MAX_POINTS}: use samples <= 23'):
        workspace3d(four, samples=40)


def test_cli_draws_the_two_tendon_surface(tmp_path):
    png = tmp_path / 'ws.png'
    out = subprocess.run([sys.executable, '-m', 'softarm_model.cli', 'workspace', '--params',
                          SOROMOX, '--out', str(png), '--samples', '9', '--json'],
                         capture_output=True, text=True, cwd=ROOT, timeout=180)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc['whole_box'] and doc['tendons'] == ['tendon_1', 'tendon_2']
    assert doc['surface_points'] + doc['unsolved_points'] == 81
    assert doc['z_m'][1] - doc['z_m'][0] > 0.1 and png.stat().st_size > 10000
