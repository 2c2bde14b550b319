"""`softarm solve` as a user runs it: real process, real output, clean errors."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from softarm_model.model import ArmParams, solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args):
    """Run the installed ``softarm`` CLI module in a subprocess."""
    return subprocess.run([sys.executable, '-m', 'softarm_model.cli', *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_prints_tip_and_status():
    """The summary line carries the tip of the reference solve."""
    out = run('solve', '--t1', '7.43', '--t2', '0')
    assert out.returncode == 0, out.stderr
    assert 'x=0.129008' in out.stdout and 'y=0.061451' in out.stdout
    assert 'status=ok' in out.stdout


def test_json_has_contract_keys_and_matches_core(tmp_path):
    """--json gives CONTRACT.md keys; the curve equals the core solve; --params is honoured."""
    params_file = tmp_path / 'p.yaml'
    params_file.write_text('softarm_shape:\n  ros__parameters:\n    mu: 0.1\n')
    out = run('solve', '--t1', '8', '--json', '--params', str(params_file),
              '--releasing', 't1')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc['status'] == 'ok' and doc['warnings'] == []
    for key in ('X', 'x', 'y', 'phi', 'N', 'M', 'Q', 'T1', 'T2'):
        assert len(doc['curve'][key]) == ArmParams().nodes
    core = solve(ArmParams(mu=0.1), [8, 0], directions=[-1, 1])
    assert abs(doc['tip']['x'] - core.tip[0]) < 1e-12
    assert abs(doc['curve']['T1'][-1] - 8.841574) < 1e-5  # releasing, MODEL.md


def test_plot_writes_png(tmp_path):
    """--plot draws a PNG."""
    png = tmp_path / 'shape.png'
    out = run('solve', '--t1', '9', '--plot', str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('args,fragment', [
    (('--t1', '-2'), 'non-negative'),
    (('--t1', 'nan'), 'finite'),
    (('--t1', '5', '--params', '/nonexistent.yaml'), 'cannot read'),
])
def test_errors_are_one_line_without_traceback(args, fragment):
    """Bad input exits non-zero with a message on stderr and no traceback."""
    out = run('solve', *args)
    assert out.returncode == 1
    assert fragment in out.stderr and 'Traceback' not in out.stderr


def test_out_of_range_warns_on_stderr():
    """Laws used outside their calibrated range warn."""
    out = run('solve', '--t1', '30', '--t2', '10')
    assert out.returncode == 0 and 'calibrated' in out.stderr


def test_tensions_option_in_file_order_3d_json():
    """--tensions a,b,c on a 3-D file: tip with z and the quaternion, equal to the core."""
    from softarm_model.model import load_params
    path = os.path.join(ROOT, 'config', 'i_support_3t.yaml')
    out = run('solve', '--tensions', '3,6,1', '--params', path, '--json')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert set(doc['tip']) == {'x', 'y', 'z', 'qw', 'qx', 'qy', 'qz'}
    core = solve(load_params(path), [3, 6, 1])
    assert np.abs(np.array([doc['tip'][k] for k in ('x', 'y', 'z', 'qw', 'qx', 'qy', 'qz')]) -
                  core.tip).max() < 1e-12
    assert list(doc['curve']['T']) == ['tendon_1', 'tendon_2', 'tendon_3']
    assert doc['curve']['T']['tendon_2'][0] == 6.0


def test_tensions_option_on_the_planar_file_equals_t1_t2():
    """--tensions 8,2 on the planar file prints what --t1 8 --t2 2 prints (phi kept)."""
    a = run('solve', '--tensions', '8,2', '--json')
    b = run('solve', '--t1', '8', '--t2', '2', '--json')
    assert a.returncode == 0 and a.stdout == b.stdout
    assert 'phi' in json.loads(a.stdout)['tip']


def test_tentacle_markers_in_json():
    """The soromox file gives its four markers, M4 being the tip tracker."""
    out = run('solve', '--tensions', '3.076923,0', '--params',
              os.path.join(ROOT, 'config', 'soromox.yaml'), '--json')
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert [m['name'] for m in doc['markers']] == ['M1', 'M2', 'M3', 'M4']
    # m1_u01 measured M4 (identification.csv): within 15 mm
    m4 = np.array([doc['markers'][3][k] for k in 'xyz'])
    assert np.linalg.norm(m4 - [0.317484, 0.053447, -0.113818]) < 0.015


@pytest.mark.parametrize('args,fragment', [
    (('--tensions', '1,2'), None),
    (('--tensions', '1,2', '--params', 'config/i_support_3t.yaml'), 'needs 3 values'),
    (('--tensions', '1,x,2', '--params', 'config/i_support_3t.yaml'), 'numbers separated'),
    (('--tensions', '1,2', '--t1', '3'), 'not both'),
    (('--params', 'config/i_support_3t.yaml'), 'give the tensions'),
    (('--tensions', '1,2,3', '--params', 'config/i_support_3t.yaml', '--releasing', 'tx'),
     "unknown tendon 'tx'"),
])
def test_tensions_errors(args, fragment):
    """Wrong counts or names: one line, no traceback."""
    out = run('solve', *args)
    if fragment is None:
        assert out.returncode == 0, out.stderr
        return
    assert out.returncode == 1 and fragment in out.stderr and 'Traceback' not in out.stderr
