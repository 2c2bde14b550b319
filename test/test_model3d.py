"""The 3-D rod (docs/model3d.md): planar special case, symmetry, invariants, order, scipy."""
import csv
import dataclasses
import math
import os

import numpy as np
import pytest
from shared_data import needs, SOROMOX_DATA

from softarm_model.model import load_params, solve, Status
from softarm_model.model.arm import Body, check_tendon_names, Marker, Tendon
from softarm_model.model.reference3d import solve_reference

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')
PLANAR = load_params(os.path.join(CONFIG, 'softarm.yaml'))
THREE = load_params(os.path.join(CONFIG, 'i_support_3t.yaml'))
TENTACLE = load_params(os.path.join(CONFIG, 'soromox.yaml'))
SOROMOX_CSV = os.path.join(SOROMOX_DATA, 'identification.csv')


def positions(result):
    """Stack x, y and z (0 for a planar result) into (..., nodes, 3)."""
    z = result.z if result.spatial else np.zeros_like(result.x)
    return np.stack([result.x, result.y, z], axis=-1)


@pytest.mark.parametrize('params,tensions,directions', [
    (PLANAR, (7.43, 0.0), None),
    (PLANAR, (20.0, 10.0), None),
    (PLANAR, (2.0, 8.0), None),
    (PLANAR.replace(mu=0.1), (8.0, 0.0), (-1, -1)),
    (PLANAR.replace(mu=0.1), (8.0, 3.0), (1, -1)),
    (PLANAR.replace(payload_mass=0.03, base_tilt=0.2), (8.0, 1.0), None),
    (PLANAR.replace(gravity=(0.0, 0.0)), (9.6, 0.0), None),
])
def test_planar_file_through_the_spatial_solver(params, tensions, directions):
    """config/softarm.yaml (tendon_1 at 0, tendon_2 at pi) gives the planar curve to 1e-9 m."""
    planar = solve(params, tensions, directions=directions)
    spatial = solve(params, tensions, directions=directions, model='spatial')
    assert planar.ok and spatial.ok
    assert np.abs(positions(spatial) - positions(planar)).max() < 1e-9
    assert np.abs(spatial.T - planar.tendon_tensions).max() < 1e-9
    assert np.abs(spatial.N - planar.N).max() < 1e-9
    # the section frame is a rotation by phi about z: q = (cos phi/2, 0, 0, sin phi/2)
    half = planar.phi / 2
    q = np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], axis=-1)
    assert np.abs(spatial.quaternion - q).max() < 1e-9
    # backbone moment about z is -M of MODEL.md (m = EI lambda u, M = -EI lambda phi')
    assert np.abs(spatial.M[:, 2] + planar.M).max() < 1e-9


def test_planar_batch_through_the_spatial_solver():
    """A batch of tension pairs matches the planar batch sample by sample."""
    rng = np.random.default_rng(1)
    tensions = rng.uniform(0, 10, (300, 2))
    planar = solve(PLANAR, tensions)
    spatial = solve(PLANAR, tensions, model='spatial')
    assert planar.ok.all() and spatial.ok.all()
    assert np.abs(positions(spatial) - positions(planar)).max() < 1e-9


@pytest.mark.parametrize('tension', [0.0, 2.0, 5.0, 10.0])
def test_equal_tensions_do_not_bend(tension):
    """Three equal tensions 120 deg apart: straight arm, identity frames, only stretch."""
    result = solve(THREE, [tension] * 3)
    assert result.ok
    assert np.abs(result.y).max() < 1e-12 and np.abs(result.z).max() < 1e-12
    assert np.abs(result.quaternion - [1, 0, 0, 0]).max() < 1e-12
    # straight: x(L) = integral of lambda, hanging under its weight with the tendons' pull
    assert result.x[-1] < THREE.length if tension > 1.0 else True


@pytest.mark.parametrize('index', [0, 1, 2])
@pytest.mark.parametrize('tension', [2.73, 7.43, 10.9])
def test_one_tendon_bends_in_its_own_plane_as_the_planar_arm(index, tension):
    """One tendon at angle theta bends toward azimuth theta, exactly like the planar T1."""
    theta = THREE.tendons[index].angle
    tensions = np.zeros(3)
    tensions[index] = tension
    result = solve(THREE, tensions)
    planar = solve(PLANAR, [tension, 0.0])
    assert result.ok and planar.ok
    e = np.array([math.cos(theta), math.sin(theta)])
    radial = result.y * e[0] + result.z * e[1]
    across = -result.y * e[1] + result.z * e[0]
    assert np.abs(across).max() < 1e-12
    assert np.abs(result.x - planar.x).max() < 1e-9
    assert np.abs(radial - planar.y).max() < 1e-9
    assert math.atan2(result.z[-1], result.y[-1]) == pytest.approx(
        math.atan2(math.sin(theta), math.cos(theta)), abs=1e-9)


def _tip_invariants(params, result):
    tendons = params.arm_tendons
    at_tip = [k for k, t in enumerate(tendons) if t.anchor >= params.length - 1e-12]
    tl = result.T[-1]
    moment = np.zeros(3)
    for k in at_tip:
        t = tendons[k]
        d = float(t.offset_at(params.length))
        moment += tl[k] * d * np.array([0.0, math.sin(t.angle), -math.cos(t.angle)])
    tangent = result.rotation[-1][:, 0]
    payload = params.payload_mass * np.dot(params.gravity_vector3, tangent)
    return (result.N[-1], payload - sum(tl[k] for k in at_tip)), (result.M[-1], -moment)


@pytest.mark.parametrize('params,tensions,directions', [
    (THREE, (3.0, 6.0, 1.0), None),
    (THREE.replace(mu=0.15), (8.0, 2.0, 0.5), (1, -1, 1)),
    (THREE.replace(payload_mass=0.03, gravity=(6.0, 4.0, 5.0)), (4.0, 1.0, 7.0), None),
    (TENTACLE, (3.0, 1.0), None),
    (TENTACLE.replace(mu=0.05, payload_mass=0.01), (2.0, 5.0), (-1, 1)),
])
def test_tip_free_end_invariants(params, tensions, directions):
    """At the free tip: N = payload along t - tendon pull, backbone moment = -tendon moment."""
    result = solve(params, tensions, directions=directions)
    assert result.ok
    (n, n_expected), (m, m_expected) = _tip_invariants(params, result)
    assert n == pytest.approx(n_expected, abs=1e-9)
    assert np.abs(m - m_expected).max() < 1e-9
    # friction: each tension decays (pulling) or grows (releasing) along the arm, eq. (1)
    dirs = np.ones(len(tensions)) if directions is None else np.asarray(directions)
    if params.mu > 0:
        for k, sign in enumerate(dirs):
            if tensions[k] > 0:
                assert (result.T[-1, k] - tensions[k]) * sign < 0


def test_passive_tip_segment_carries_no_tendon_load():
    """Beyond the anchors (soromox segment 2), tensions stop and the tip moment is zero."""
    result = solve(TENTACLE, [4.0, 0.0])
    assert result.ok
    beyond = result.X > 0.305 + 1e-12
    assert np.abs(result.M[-1]).max() < 1e-9 and abs(result.N[-1]) < 1e-12
    # no tendon beyond the anchor: the axial force is the weight's component only
    assert np.all(np.abs(result.N[beyond]) < 0.1)


def test_tendon_anchored_midway_gives_an_arc_then_a_straight_line():
    """Weightless arm, tendon anchored at L/2: circular arc up to it, straight beyond (exact)."""
    params = THREE.replace(gravity=(0.0, 0.0, 0.0), nodes=101, tendons=(
        Tendon('a', 0.0, 0.03, 0.075), Tendon('b', 2.0, 0.03, 0.15)))
    tension = 6.0
    result = solve(params, [tension, 0.0])
    assert result.ok
    ae = params.ae(tension)
    lam = math.sqrt(1.0 - 2.0 * tension / ae)          # eq. (23)-(24), N = -T
    kappa = tension * 0.03 / (params.ei(tension) * lam)  # m = EI lambda u
    arc = result.X <= 0.075 + 1e-12
    X = result.X[arc]
    assert np.abs(result.x[arc] - lam / kappa * np.sin(kappa * X)).max() < 1e-10
    assert np.abs(result.y[arc] - lam / kappa * (1 - np.cos(kappa * X))).max() < 1e-10
    phi = kappa * 0.075
    tip = np.array([lam / kappa * math.sin(phi), lam / kappa * (1 - math.cos(phi))]) + \
        0.075 * np.array([math.cos(phi), math.sin(phi)])     # lambda = 1 beyond: N = 0
    assert np.abs([result.x[-1] - tip[0], result.y[-1] - tip[1]]).max() < 1e-10
    assert np.abs(result.z).max() < 1e-12


@pytest.mark.parametrize('params,tensions,grids', [
    (THREE.replace(mu=0.1), (3.0, 6.0, 1.0), (21, 41, 81)),
    (TENTACLE, (2.0, 4.0), (41, 81, 161)),
])
def test_rk4_converges_with_order_four(params, tensions, grids):
    """Tip error against a fine grid falls by about 2^4 per halving of the step."""
    fine = solve(params.replace(nodes=1281), tensions)
    errors = []
    for nodes in grids:
        result = solve(params.replace(nodes=nodes), tensions)
        assert result.ok
        errors.append(np.linalg.norm(positions(result)[-1] - positions(fine)[-1]))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.5) & (orders < 4.6)), orders


@pytest.mark.parametrize('params,tensions,directions', [
    (THREE.replace(mu=0.1, nodes=201), (3.0, 6.0, 1.0), (1, -1, 1)),
    (THREE.replace(payload_mass=0.02, gravity=(7.0, 0.0, 6.5), nodes=201), (5.0, 0.0, 2.0),
     None),
    (TENTACLE.replace(nodes=401, mu=0.05), (1.5, 6.0), (1, -1)),
])
def test_scipy_reference_agrees(params, tensions, directions):
    """The scipy reference (DOP853 + hybr) of the same equations agrees to 1e-7 m."""
    result = solve(params, tensions, directions=directions)
    X, reference, _, success = solve_reference(params, tensions, directions, X=result.X)
    assert result.ok and success
    assert np.abs(positions(result) - reference).max() < 1e-7


def test_the_three_tendon_config_solves():
    """The shipped 3-tendon config solves."""
    assert solve(THREE, [[1, 2, 3], [9, 0, 4], [0, 0, 11]]).ok.all()


@needs(SOROMOX_CSV)
def test_the_tentacle_meets_its_data():
    """The tentacle's markers land near the measured ones (shared/data/soromox)."""
    with open(SOROMOX_CSV, encoding='utf-8') as stream:
        rows = list(csv.DictReader(stream))
    tensions = [[float(r['T1_N']), float(r['T2_N'])] for r in rows]
    measured = np.array([[[float(r[f'm{k}_{a}_m']) for a in 'xyz'] for k in range(1, 5)]
                         for r in rows])
    result = solve(TENTACLE, tensions)
    assert result.ok.all() and result.markers.shape == (len(rows), 4, 3)
    mean = np.linalg.norm(result.markers - measured, axis=-1).mean(axis=0)
    # The authors' identified model: 11.3, 16.2, 15.8, 33.2 mm on these 8 cases.
    assert np.all(mean < [0.013, 0.020, 0.023, 0.060]), mean
    # M4 is the tip tracker: the sensor 8 mm beyond the tip along the axis
    assert np.abs(result.markers[:, 3] - result.sensor).max() < 1e-12


def test_markers_ride_the_section_frame():
    """A marker is its centroid plus the rigid offset rotated by the section frame."""
    result = solve(TENTACLE, [5.0, 2.0])
    for k, marker in enumerate(TENTACLE.markers):
        i = int(np.argmin(np.abs(result.X - marker.s)))
        assert result.X[i] == pytest.approx(marker.s, abs=1e-12)
        expected = positions(result)[i] + result.rotation[i] @ np.array(marker.offset)
        assert np.abs(result.markers[k] - expected).max() < 1e-15


def test_non_convergence_is_a_status():
    """Too few iterations: NOT_CONVERGED with a NaN curve, never a shape."""
    result = solve(TENTACLE.replace(max_iterations=1), [5.0, 2.0])
    assert result.status == Status.NOT_CONVERGED
    assert np.isnan(result.x).all() and np.isnan(result.tip).all()


def test_warm_start_and_batch_agree_with_cold():
    """Warm starts and the parallel batch land on the same solution as a cold solve."""
    rng = np.random.default_rng(3)
    tensions = rng.uniform(0, 9, (200, 3))
    batch = solve(THREE, tensions)
    cold = [solve(THREE, t) for t in tensions[:20]]
    assert batch.ok.all()
    for i, c in enumerate(cold):
        assert np.abs(positions(c) - positions(batch)[i]).max() < 1e-10
    warm = solve(THREE, tensions[0] + 0.01, initial=cold[0])
    assert warm.ok and warm.iterations < cold[0].iterations
    assert np.abs(positions(warm) - positions(solve(THREE, tensions[0] + 0.01))).max() < 1e-10


def _file(tmp_path, body):
    path = tmp_path / 'p.yaml'
    path.write_text('softarm_shape:\n  ros__parameters:\n' + body)
    return path


TENDONS3 = ('    tendons:\n      names: [a, b, c]\n'
            '      a: {angle: 0.0, offset: 0.03}\n      b: {angle: 2.1, offset: 0.03}\n'
            '      c: {angle: 4.2, offset: 0.03}\n')


@pytest.mark.parametrize('body,fragment', [
    ('    lenght: 0.2\n', 'unknown parameter lenght (did you mean length?)'),
    ('    gravity: 9.81\n', 'gravity must be a list of numbers'),
    ('    gravity:\n', 'gravity must be a list of numbers'),
    ('    gravity: {x: 9.81}\n', 'gravity must be a value, not a mapping'),
    ('    ei: [0.0013, 0.025]\n', 'ei must be a mapping'),
    ('    length:\n', 'length must be a finite number'),
    ('    ei:\n      coefficients: [0, 0]\n', 'ei.coefficients: the law is not positive'),
    ('    ei:\n      coefficients: [-0.01, 0.025]\n      calibrated_range: [0, 11]\n',
     'ei.coefficients: the law is not positive at T = 2.5'),
    ('    ae:\n      coefficients: [-1.0, 5.0]\n', 'ae.coefficients'),
    (TENDONS3.replace('c: {angle: 4.2, offset: 0.03}', 'c: {angle: 4.2, offset: 0.03, '
                      'anchor: 0.2}'), 'tendons.c.anchor = 0.2 m lies beyond the arm'),
    (TENDONS3.replace('b: {angle: 2.1, offset: 0.03}', 'b: {angle: 2.1, ofset: 0.03}'),
     'tendons.b.ofset (did you mean tendons.b.offset?)'),
    (TENDONS3 + '      d: {angle: 1.0, offset: 0.03}\n', '"d" is not in tendons.names'),
    (TENDONS3 + '    tendon_offset: 0.02\n', 'drop tendon_offset'),
    (TENDONS3.replace('names: [a, b, c]', 'names: [a, b, c, a]'), 'must be distinct'),
    ('    length: 0.36\n    body:\n      stations: [0.0, 0.36]\n      radius: [0.01, 0.005]\n'
     '      youngs_modulus: 3.0e5\n      density: 1300.0\n'
     '    tendons:\n      names: [a]\n      a: {angle: 0.0, offset: 0.008}\n',
     'tendons.a.offset: 0.008 m at s = 0.36 m is larger than the body radius 0.005 m'),
    ('    length: 0.36\n    body:\n      stations: [0.0, 0.2, 0.36]\n'
     '      ei: [0.01, -0.001, 0.01]\n      ae: [100, 100, 100]\n      gj: [0.01, 0.01, 0.01]\n'
     '      mass_per_length: [0.4, 0.4, 0.4]\n',
     'body.ei must be > 0 everywhere along s, got -0.001 at s = 0.2 m'),
    ('    body:\n      stations: [0.0, 0.15]\n      radius: [0.01, 0.01]\n'
     '      youngs_modulus: 3.0e5\n      density: 1300.0\n    mass: 0.2\n',
     'mass is given by body'),
    ('    marker_points:\n      names: [m]\n      m: {s: 0.3}\n', 'marker_points.m.s = 0.3 m'),
])
def test_bad_params_files_name_the_field(tmp_path, body, fragment):
    """Each bad file is one ValueError that names the field."""
    with pytest.raises(ValueError) as err:
        load_params(_file(tmp_path, body))
    assert fragment in str(err.value)
    assert '\n' not in str(err.value)


@pytest.mark.parametrize('text,fragment', [
    ('', 'is empty'),
    ('other_node:\n  ros__parameters:\n    length: 0.1\n', 'softarm_shape'),
    ('softarm_shape:\n  ros__parameters:\n', 'softarm_shape'),
])
def test_empty_and_foreign_files_are_refused(tmp_path, text, fragment):
    """An empty file, or one keyed to another node, is refused (no silent defaults)."""
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=fragment):
        load_params(path)


def test_yaml11_float_text_reads_as_the_node_reads_it(tmp_path):
    """'tolerance: 1e-10' (a string to YAML 1.1) loads as the float, as the node takes it."""
    params = load_params(_file(tmp_path, '    tolerance: 1e-10\n    mu: 5e-2\n'))
    assert params.tolerance == 1e-10 and params.mu == 0.05


def test_node_keys_and_3d_round_trip(tmp_path):
    """Node-only keys pass the schema; a 3-D arm saves and loads unchanged."""
    load_params(_file(tmp_path, '    frame_id: base\n    markers:\n      enabled: false\n'
                                '    qos:\n      input:\n        depth: 5\n'))
    from softarm_model.model import save_params
    for params in (THREE, TENTACLE):
        path = tmp_path / 'round.yaml'
        save_params(params, path)
        assert load_params(path) == params


def test_tendon_names_check():
    """Check JointState names against the params' tendons (any order): the order map."""
    assert check_tendon_names(THREE, ['tendon_3', 'tendon_1', 'tendon_2']) == [1, 2, 0]
    with pytest.raises(ValueError, match='tendons: the input names'):
        check_tendon_names(THREE, ['tendon_1', 'tendon_2'])
    with pytest.raises(ValueError, match='tendons'):
        check_tendon_names(PLANAR, ['tendon_1', 'tendon_1'])


def test_api_errors_name_the_field():
    """The frozen types refuse bad values directly too."""
    with pytest.raises(ValueError, match='tensions must have shape'):
        solve(THREE, [1.0, 2.0])
    with pytest.raises(ValueError, match='tendons.t.offset must stay > 0'):
        Tendon('t', 0.0, 0.01, 0.15, offset_slope=-0.1)
    with pytest.raises(ValueError, match='marker_points.m.offset'):
        Marker('m', 0.1, (0.0, 1.0))
    with pytest.raises(ValueError, match='body.radius'):
        Body((0.0, 0.1), radius=(0.01, 0.0), youngs_modulus=1e5, density=1e3)
    with pytest.raises(ValueError, match='model="spatial"'):
        solve(THREE, [1, 2, 3], model='planar')


def test_points_at_interpolates_the_3d_curve_to_fourth_order():
    """points_at on a 3-D result: Hermite with lambda R e_x, close to a fine solve."""
    tensions = (3.0, 6.0, 1.0)
    coarse = solve(THREE.replace(nodes=41), tensions)
    fine = solve(THREE.replace(nodes=641), tensions)
    arc = fine.X[::5]                   # mostly between the coarse nodes
    points = coarse.points_at(arc)
    assert points.shape == (arc.size, 3)
    assert np.abs(points - positions(fine)[::5]).max() < 1e-8
    assert np.abs(coarse.points_at(coarse.X) - positions(coarse)).max() < 1e-15


def _soft_tentacle():
    """Return the SoRoMoX tentacle at a calibrated stiffness: a thin, soft, tapered end."""
    params = load_params(os.path.join(CONFIG, 'soromox.yaml'))
    body = dataclasses.replace(params.body, youngs_modulus=681462.0, ei_law=(0.1753, 1.0))
    return params.replace(ei_scale=0.2354, body=body)


def _chord_over_arc(result):
    """
    Largest node-to-node chord over its stretched arc length (<= 1 for a curve).

    The larger lambda of the two nodes bounds a step's stretch: at a tendon anchor the node
    stores the proximal (compressed) side.
    """
    points = np.stack([result.x, result.y, result.z], axis=-1)
    chords = np.linalg.norm(np.diff(points, axis=-2), axis=-1)
    lam = np.maximum(result.lam[..., 1:], result.lam[..., :-1])
    return np.max(chords / (lam * np.diff(result.X)), axis=-1)


def test_a_root_the_grid_cannot_resolve_is_not_a_shape():
    """
    A cold solve no longer accepts a spiral of the thin end where R stopped being a rotation.

    From the straight arm, tendon_1 at 2.77 N and tendon_2 at 1.0 N once met m(L) = 0 on a
    distal end that RK4 could not follow: status OK, the tip 19 m from the base. The solve
    now finds the shape that a warm start from 0.5 N reaches.
    """
    params = _soft_tentacle()
    cold = solve(params, [2.7669, 1.0])
    warm = solve(params, [[2.7669, 0.5], [2.7669, 1.0]])
    assert cold.ok and np.all(warm.status == Status.OK)
    np.testing.assert_allclose(cold.sensor, warm.sensor[1], atol=1e-6)
    assert _chord_over_arc(cold) <= 1.0 + 1e-3
    assert np.linalg.norm(cold.sensor) < params.length + params.sensor_offset


def test_every_solved_shape_is_a_curve_of_the_arm():
    """Over a tension grid of the soft tentacle, each OK solve is a curve: chord <= arc."""
    params = _soft_tentacle()
    rng = np.random.default_rng(3)
    tensions = rng.uniform(0.0, 8.0, size=(40, 2))
    tensions[rng.random(40) < 0.5, rng.integers(0, 2)] = 0.0
    for row in tensions:
        result = solve(params, row)
        if result.ok:
            assert _chord_over_arc(result) <= 1.0 + 1e-3, row
    batch = solve(params, tensions)
    assert np.all(_chord_over_arc(batch)[batch.status == Status.OK] <= 1.0 + 1e-3)


def test_cold_solves_of_the_tentacle_reach_the_batch_shapes():
    """
    The tentacle's 22 recorded inputs (geometry.md), solved cold one at a time, all succeed.

    A cold start on this soft, tapered arm leans on the continuation in the tensions. With
    fixed quarter stages, three of them failed (5.54 N alone, 6.15 N with 3.08 or 4.62 N),
    while a batch solve, warm from its neighbours, found them.
    """
    params = _soft_tentacle()
    levels = [0.05, 0.1, 0.12, 0.15, 0.18, 0.2, 0.25]
    pairs = [(u, 0.0) for u in levels] + [(0.0, u) for u in levels] + [
        (0.1, 0.1), (0.2, 0.2), (0.1, 0.2), (0.15, 0.2), (0.2, 0.1), (0.2, 0.15),
        (0.1, 0.05), (0.05, 0.1)]
    tensions = np.array(pairs) / 0.0325
    batch = solve(params, tensions)
    assert np.all(batch.status == Status.OK)
    for row, sensor in zip(tensions, batch.sensor):
        cold = solve(params, row)
        assert cold.ok, row
        np.testing.assert_allclose(cold.sensor, sensor, atol=1e-6)


@pytest.mark.parametrize('body', [
    Body(stations=(0.0, 0.305, 0.36), radius=(0.01541, 0.00642, 0.0048),
         youngs_modulus=3e5, density=1318.0),
    Body(stations=(0.0, 0.1, 0.2, 0.3), kind='profiles', ei=(1.0, 2.0, 0.5, 0.1),
         ae=(1.0, 1.0, 1.0, 1.0), gj=(1.0, 1.0, 1.0, 1.0),
         mass_per_length=(0.3, 0.1, 0.2, 0.05))])
def test_mass_beyond_is_the_mass_between_s_and_the_end(body):
    """Body.mass_beyond (the solver's weight table, vectorised) is mass_between, bit for bit."""
    s = np.concatenate([np.linspace(0.0, body.length, 37), body.stations])
    expected = [body.mass_between(x, body.length) for x in s]
    assert np.array_equal(body.mass_beyond(s), expected)         # the same sums, bits
    assert body.mass_beyond(body.length) == 0.0
    assert float(body.mass_beyond(0.0)) == pytest.approx(body.mass_between(0.0, body.length),
                                                         rel=1e-14)
