"""`softarm inverse` and `softarm workspace` as a user runs them: real processes."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from softarm_model.model import ArmParams, load_params, solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args):
    """Run the ``softarm`` CLI module in a subprocess."""
    return subprocess.run([sys.executable, '-m', 'softarm_model.cli', *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=180)


def test_inverse_json_round_trip(tmp_path):
    """CONTRACT.md keys; the tensions put the tip at the target; names from the file."""
    params_file = tmp_path / 'p.yaml'
    params_file.write_text('softarm_shape:\n  ros__parameters:\n    mu: 0.05\n'
                           '    tendon_names: [left, right]\n')
    params = ArmParams(mu=0.05)
    x, y = solve(params, [6.0, 0.5]).tip[:2]
    out = run('inverse', '--x', repr(float(x)), '--y', repr(float(y)),
              '--params', str(params_file), '--min-tension', '0.5', '--json')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc['status'] == 'REACHED' and doc['distance_m'] <= 1e-9
    assert list(doc['tensions']) == ['left', 'right']
    assert set(doc['tip']) >= {'x', 'y', 'phi'}
    tip = solve(params, [doc['tensions']['left'], doc['tensions']['right']]).tip
    assert np.hypot(tip[0] - x, tip[1] - y) <= 1e-6
    assert doc['tensions']['right'] == pytest.approx(0.5, abs=1e-9)


def test_inverse_outside_is_nearest_with_distance():
    """A target beyond reach answers NEAREST, exit 0, with the distance in the summary."""
    out = run('inverse', '--x', '0.2', '--y', '0.0')
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith('NEAREST:') and 'distance=0.0476 m' in out.stdout


@pytest.mark.parametrize('args, fragment', [
    (('--x', 'nan', '--y', '0'), '--x must be a finite number, got nan'),
    (('--x', '0.1', '--y', '0', '--max-tension', '-1'), 'minimum < maximum'),
    (('--x', '0.1', '--y', '0', '--params', '/nonexistent.yaml'), 'cannot read params'),
])
def test_inverse_bad_input_is_one_line(args, fragment):
    """Bad input: exit 1, one line on stderr, no traceback."""
    out = run('inverse', *args)
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and 'Traceback' not in out.stderr


def test_workspace_draws_and_summarises(tmp_path):
    """The figure is written; the extent covers the straight and fully bent tips."""
    png = tmp_path / 'ws.png'
    out = run('workspace', '--out', str(png), '--max-tension', '8', '--lines', '41', '--json')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert png.stat().st_size > 10000
    bent = solve(ArmParams(), [8.0, 0.0]).tip
    straight = solve(ArmParams(), [0.0, 0.0]).tip
    assert doc['y_m'][1] == pytest.approx(bent[1], abs=1e-12)
    assert doc['x_m'][1] == pytest.approx(straight[0], abs=1e-12)
    assert len(doc['boundary_segments']) > 40


I_SUPPORT = os.path.join(ROOT, 'config', 'i_support_3t.yaml')


def test_inverse_3d_json_round_trip():
    """3-D: tensions named by the file's tendons, tip x, y, z and the quaternion."""
    params = load_params(I_SUPPORT)
    result = solve(params, [3.0, 0.0, 1.5])
    x, y, z = result.tip[:3]
    out = run('inverse', '--x', repr(float(x)), '--y', repr(float(y)), '--z', repr(float(z)),
              '--params', I_SUPPORT, '--json')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc['status'] == 'REACHED' and doc['distance_m'] <= 1e-9
    assert list(doc['tensions']) == ['tendon_1', 'tendon_2', 'tendon_3']
    assert list(doc['tip']) == ['x', 'y', 'z', 'qw', 'qx', 'qy', 'qz']
    back = solve(params, list(doc['tensions'].values())).tip
    np.testing.assert_allclose([doc['tip'][k] for k in doc['tip']], back, atol=1e-12)
    assert np.linalg.norm(back[:3] - result.tip[:3]) <= 1e-6
    np.testing.assert_allclose(list(doc['tensions'].values()), [3.0, 0.0, 1.5], atol=1e-5)


def test_inverse_3d_needs_z():
    out = run('inverse', '--x', '0.14', '--y', '0', '--params', I_SUPPORT)
    assert out.returncode == 1 and 'needs --z' in out.stderr
    assert 'Traceback' not in out.stderr


def test_workspace_3d_draws_the_surface(tmp_path):
    """The 3-D figure is written; the extent spans the single-tendon bends and the hang."""
    png = tmp_path / 'ws3.png'
    out = run('workspace', '--params', I_SUPPORT, '--out', str(png), '--samples', '9',
              '--json')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert png.stat().st_size > 10000
    assert doc['surface_points'] == 6 * 9 * 9
    params = load_params(I_SUPPORT)
    bent = solve(params, [11.0, 0.0, 0.0]).tip
    straight = solve(params, [0.0, 0.0, 0.0]).tip
    # Batch and single solves agree to the shooting tolerance.
    assert doc['y_m'][1] == pytest.approx(bent[1], abs=1e-9)
    assert doc['x_m'][1] >= straight[0] - 1e-9
