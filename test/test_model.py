"""Physics of the core solver: analytic limits, invariants, reference values, convergence."""
import math

import numpy as np
import pytest

from softarm_model.model import ArmParams, EFFECTS, solve, Status, StiffnessLaw

PAPER = ArmParams()
NO_GRAVITY = PAPER.replace(gravity=(0.0, 0.0))

# MODEL.md reference values (independent RK4-400 + shooting solver), paper parameters.
TABLE_REFERENCE = [
    (2.73, 0.144510, 0.028279, 0.401210),
    (3.47, 0.142263, 0.034685, 0.495744),
    (6.69, 0.131569, 0.057294, 0.846638),
    (6.94, 0.130707, 0.058737, 0.870303),
    (7.43, 0.129008, 0.061451, 0.915426),
    (7.93, 0.127262, 0.064073, 0.959844),
    (9.66, 0.121169, 0.072094, 1.102225),
    (10.90, 0.116803, 0.076958, 1.194849),
]
MORE_REFERENCE = [
    ('T1=20, T2=10', PAPER, (20, 10), (1, 1), (0.120606, 0.073579, 1.124044)),
    ('T1=30, T2=10', PAPER, (30, 10), (1, 1), (0.089001, 0.098020, 1.698029)),
    ('T1=40, T2=10', PAPER, (40, 10), (1, 1), (0.066487, 0.105883, 2.048955)),
    ('T1=8, T2=2', PAPER, (8, 2), (1, 1), (0.134650, 0.053157, 0.775298)),
    ('mu=0.1 pulling', PAPER.replace(mu=0.1), (8, 0), (1, 1), (0.127943, 0.063247, 0.934003)),
    ('mu=0.1 releasing', PAPER.replace(mu=0.1), (8, 0), (-1, -1),
     (0.126014, 0.065653, 1.000233)),
    ('payload 0.03 kg', PAPER.replace(payload_mass=0.03), (8, 0), (1, 1),
     (0.129439, 0.060919, 0.918227)),
    ('no gravity, Fig. 10', NO_GRAVITY, (9.6, 0), (1, 1), (0.116891, 0.077085, 1.166000)),
]
# Table I of the paper: tension, x_sim, y_sim (the paper's own simulation).
TABLE_I_SIM = [(2.73, 0.1429, 0.0279), (3.47, 0.1409, 0.0343), (6.69, 0.1312, 0.0603),
               (6.94, 0.1304, 0.0583), (7.43, 0.1288, 0.0610), (7.93, 0.1272, 0.0636),
               (9.66, 0.1213, 0.0717), (10.9, 0.1170, 0.0765)]

# Cases for invariants: gravity, friction both ways, payload, tilt, two tendons.
INVARIANT_CASES = {
    'gravity': (PAPER, (7.43, 0.0), (1, 1)),
    'friction pulling': (PAPER.replace(mu=0.2), (9.0, 1.0), (1, 1)),
    'friction releasing': (PAPER.replace(mu=0.2), (9.0, 1.0), (-1, -1)),
    'friction mixed': (PAPER.replace(mu=0.15), (6.0, 3.0), (1, -1)),
    'payload': (PAPER.replace(payload_mass=0.05), (8.0, 0.0), (1, 1)),
    'tilt': (PAPER.replace(base_tilt=0.3), (5.0, 0.0), (1, 1)),
    'tilt, tendon 2, payload, friction': (
        PAPER.replace(base_tilt=-0.2, payload_mass=0.02, mu=0.1), (1.0, 6.0), (1, -1)),
}


def test_circular_arc_without_gravity_and_inextensible():
    """Constant EI, no gravity, AE -> infinity: a circular arc of curvature dT Rc / EI."""
    ei = 0.03
    params = NO_GRAVITY.replace(ei=StiffnessLaw.constant(ei), ae=StiffnessLaw.constant(1e12),
                                nodes=201)
    t1, t2 = 6.0, 1.0
    r = solve(params, [t1, t2])
    kappa = (t1 - t2) * params.tendon_offset / ei
    X = r.X
    assert r.ok
    np.testing.assert_allclose(r.x, np.sin(kappa * X) / kappa, atol=1e-8, rtol=0)
    np.testing.assert_allclose(r.y, (1 - np.cos(kappa * X)) / kappa, atol=1e-8, rtol=0)
    np.testing.assert_allclose(r.phi, kappa * X, atol=1e-8, rtol=0)


def test_circular_arc_with_uniform_stretch():
    """Finite constant AE, no gravity: uniform compression lambda, arc of radius lambda/k0."""
    ei, ae = 0.03, 150.0
    params = NO_GRAVITY.replace(ei=StiffnessLaw.constant(ei), ae=StiffnessLaw.constant(ae),
                                nodes=201)
    t1, t2 = 6.0, 1.0
    r = solve(params, [t1, t2])
    lam = math.sqrt(1 - 2 * (t1 + t2) / ae)                 # eq. (23)-(24) with N = -(T1+T2)
    k0 = (t1 - t2) * params.tendon_offset / ei
    phi = k0 * r.X / lam                                     # eq. (26): phi' = -M / (EI lam)
    np.testing.assert_allclose(r.lam, lam, atol=1e-12)
    np.testing.assert_allclose(r.phi, phi, atol=1e-8, rtol=0)
    np.testing.assert_allclose(r.x, lam ** 2 * np.sin(phi) / k0, atol=1e-8, rtol=0)
    np.testing.assert_allclose(r.y, lam ** 2 * (1 - np.cos(phi)) / k0, atol=1e-8, rtol=0)
    # The deformed length is lam * L.
    seg = np.hypot(np.diff(r.x), np.diff(r.y))
    assert abs(seg.sum() - lam * params.length) < 1e-6


def test_zero_tension_hangs_straight():
    """Without tension or tilt the arm hangs straight down, stretched by its own weight."""
    r = solve(PAPER, [0.0, 0.0])
    assert r.ok
    np.testing.assert_allclose(r.y, 0.0, atol=1e-15)
    assert r.x[-1] > PAPER.length  # Green-Lagrange stretch under weight: lambda > 1


@pytest.mark.parametrize('name', sorted(INVARIANT_CASES))
def test_tip_free_end_invariants(name):
    """MODEL.md: N(L) = -(T1+T2)(L) + payload force, M(L) = -(T1-T2)(L) Rc, Q(L) = 0."""
    params, tensions, directions = INVARIANT_CASES[name]
    r = solve(params.replace(tolerance=1e-12), tensions, directions=directions)
    assert r.ok, r.message
    gx, gy = params.gravity_vector
    mp = params.payload_mass
    c, s = math.cos(r.phi[-1]), math.sin(r.phi[-1])
    t1, t2 = r.T1[-1], r.T2[-1]
    assert abs(r.M[-1] + (t1 - t2) * params.tendon_offset) < 1e-9
    assert abs(r.N[-1] - (-(t1 + t2) + mp * (c * gx + s * gy))) < 1e-9
    assert abs(r.Q[-1] - mp * (c * gy - s * gx)) < 1e-9
    if mp == 0:
        assert abs(r.N[-1] + (t1 + t2)) < 1e-9
        assert abs(r.Q[-1]) < 1e-9


@pytest.mark.parametrize('name', sorted(INVARIANT_CASES))
def test_base_moment_balances_weight(name):
    """Eq. (30): M(0) = -(T1-T2)(0) Rc + moment of the weight about the base (global balance)."""
    params, tensions, directions = INVARIANT_CASES[name]
    params = params.replace(nodes=401)
    r = solve(params, tensions, directions=directions)
    gx, gy = params.gravity_vector
    rho0 = params.mass / params.length
    # Simpson's rule on the node positions (O(h^4), independent of the integrator).
    w = np.ones(r.X.size)
    w[1:-1:2], w[2:-1:2] = 4, 2
    h = r.X[1] - r.X[0]
    ix, iy = (h / 3 * np.sum(w * r.x), h / 3 * np.sum(w * r.y))
    moment = params.payload_mass * (r.x[-1] * gy - r.y[-1] * gx) + rho0 * (ix * gy - iy * gx)
    expected = -(r.T1[0] - r.T2[0]) * params.tendon_offset - moment
    assert abs(r.M[0] - expected) < 1e-9


@pytest.mark.parametrize('tension,x,y,phi', TABLE_REFERENCE)
def test_reference_values_table(tension, x, y, phi):
    """MODEL.md reference tips (6 decimals) to 1e-5 m and 1e-5 rad."""
    r = solve(PAPER, [tension, 0.0])
    np.testing.assert_allclose(r.tip, [x, y, phi], atol=1e-5, rtol=0)


@pytest.mark.parametrize('name,params,tensions,directions,expected', MORE_REFERENCE,
                         ids=[c[0] for c in MORE_REFERENCE])
def test_reference_values_more_cases(name, params, tensions, directions, expected):
    """MODEL.md reference cases: two tendons, friction both ways, payload, no gravity."""
    r = solve(params, tensions, directions=directions)
    np.testing.assert_allclose(r.tip, expected, atol=1e-5, rtol=0)


def test_reference_friction_tip_tensions():
    """MODEL.md: T1(L) = 7.286630 N pulling and 8.841574 N releasing at T1 = 8, mu = 0.1."""
    params = PAPER.replace(mu=0.1)
    assert abs(solve(params, [8, 0], directions=[1, 1]).T1[-1] - 7.286630) < 1e-5
    assert abs(solve(params, [8, 0], directions=[-1, -1]).T1[-1] - 8.841574) < 1e-5


@pytest.mark.parametrize('tension,x_sim,y_sim', TABLE_I_SIM)
def test_paper_table_i_simulation(tension, x_sim, y_sim):
    """The paper's own simulated tips (Table I) lie within 3.5 mm of ours."""
    r = solve(PAPER, [tension, 0.0])
    assert math.hypot(r.tip[0] - x_sim, r.tip[1] - y_sim) < 3.5e-3


@pytest.mark.parametrize('direction', [1, -1])
def test_capstan_friction(direction):
    """Pure bending (no gravity), friction: T(L)/T(0) = exp(-s mu phi_tip), eq. (1)."""
    mu = 0.25
    params = NO_GRAVITY.replace(mu=mu, nodes=201)
    r = solve(params, [7.0, 0.0], directions=[direction, direction])
    assert r.ok
    assert np.all(np.diff(r.phi) > 0)  # monotonic bending, so |phi'| integrates to phi_tip
    ratio = r.T1[-1] / r.T1[0]
    assert abs(ratio - math.exp(-direction * mu * r.phi[-1])) < 1e-10
    assert np.all(r.T2 == 0)


def test_convergence_order_is_four():
    """RK4 along X: the tip error falls as h^4 (gravity, friction, two tendons)."""
    params = PAPER.replace(mu=0.15, payload_mass=0.02, tolerance=1e-13)
    tensions = (9.0, 2.0)
    exact = solve(params.replace(nodes=2561), tensions).tip[:2]
    counts = [6, 11, 21, 41]
    errors = [np.linalg.norm(solve(params.replace(nodes=n), tensions).tip[:2] - exact)
              for n in counts]
    steps = np.log([n - 1 for n in counts])
    order = -np.polyfit(steps, np.log(errors), 1)[0]
    assert 3.7 < order < 4.3, (errors, order)


def test_default_nodes_meet_one_micrometre():
    """The default node count keeps the discretisation error of the tip below 1e-6 m."""
    for tensions in ([2.0, 0.0], [10.9, 0.0], [30.0, 10.0], [0.0, 8.0]):
        fine = solve(PAPER.replace(nodes=1601), tensions).tip[:2]
        assert np.linalg.norm(solve(PAPER, tensions).tip[:2] - fine) < 1e-6


@pytest.mark.parametrize('name', sorted(INVARIANT_CASES))
def test_shooting_agrees_with_functional_iteration(name):
    """The fast method and the paper's iteration on l (Fig. 5) agree to 1e-9 m."""
    params, tensions, directions = INVARIANT_CASES[name]
    params = params.replace(nodes=801, tolerance=1e-12)
    fast = solve(params, tensions, directions=directions)
    reference = solve(params, tensions, directions=directions, method='functional')
    assert fast.ok and reference.ok
    assert np.max(np.hypot(fast.x - reference.x, fast.y - reference.y)) < 1e-9


def test_warm_start_equals_cold_start():
    """A warm start from a nearby solution converges to the cold answer, in fewer steps."""
    previous = solve(PAPER, [7.0, 0.5])
    cold = solve(PAPER, [7.1, 0.5])
    warm = solve(PAPER, [7.1, 0.5], initial=previous)
    assert warm.ok and cold.ok
    np.testing.assert_allclose(warm.tip, cold.tip, atol=1e-10, rtol=0)
    assert warm.iterations < cold.iterations


def test_warm_start_from_a_one_sample_batch():
    """A one-sample batch warm-starts a one-sample batch or a single solve."""
    first = solve(PAPER, [[7.0, 0.5]])
    again = solve(PAPER, [[7.1, 0.5]], initial=first)
    single = solve(PAPER, [7.1, 0.5], initial=first)
    np.testing.assert_allclose(again.tip[0], single.tip, atol=1e-10)
    assert again.tip.shape == (1, 3) and single.tip.shape == (3,)


def test_batch_equals_one_by_one():
    """The parallel batch solve gives each sample's single-solve answer."""
    rng = np.random.default_rng(3)
    tensions = rng.uniform(0, 12, size=(64, 2))
    directions = rng.choice([-1.0, 1.0], size=(64, 2))
    params = PAPER.replace(mu=0.1)
    batch = solve(params, tensions, directions=directions)
    assert batch.tip.shape == (64, 3) and batch.x.shape == (64, params.nodes)
    # Each converges to the same tolerance |residual| <= 1e-10 N m from different starts
    # (the batch continues from its neighbours), so they agree far below 1e-9 m.
    for i in range(64):
        single = solve(params, tensions[i], directions=directions[i])
        np.testing.assert_allclose(batch.tip[i], single.tip, atol=1e-9, rtol=0)
        assert abs(batch.residual[i]) <= params.tolerance
    # A batch warm-started from itself converges at once to the same answer.
    again = solve(params, tensions, directions=directions, initial=batch)
    np.testing.assert_allclose(again.tip, batch.tip, atol=1e-10, rtol=0)
    assert np.all(again.iterations <= 2)


def test_swapping_tendons_mirrors_the_shape():
    """Without tilt the problem is symmetric in y: swapping T1 and T2 mirrors the arm."""
    a = solve(PAPER, [7.0, 2.0])
    b = solve(PAPER, [2.0, 7.0])
    np.testing.assert_allclose([a.x[-1], a.y[-1], a.phi[-1]],
                               [b.x[-1], -b.y[-1], -b.phi[-1]], atol=1e-12)


def test_tilt_mirrors_under_sign_change():
    """Opposite base tilts at zero tension give mirror-image shapes bent toward gravity."""
    plus = solve(PAPER.replace(base_tilt=0.2), [0, 0])
    minus = solve(PAPER.replace(base_tilt=-0.2), [0, 0])
    assert plus.y[-1] > 0
    np.testing.assert_allclose(plus.y, -minus.y, atol=1e-12)


def test_stiffness_scale_equals_scaled_law():
    """ei_scale multiplies EI: the same as scaling the law's coefficients."""
    scaled = PAPER.replace(ei_scale=1.7)
    law = StiffnessLaw(tuple(1.7 * c for c in PAPER.ei.coefficients), PAPER.ei.calibrated_range)
    np.testing.assert_allclose(solve(scaled, [6, 0]).tip, solve(PAPER.replace(ei=law), [6, 0]).tip,
                               atol=1e-12)


def test_sensor_offset_moves_along_tip_tangent():
    """The tracker sensor sits sensor_offset beyond the tip along the tip tangent."""
    r = solve(PAPER.replace(sensor_offset=0.01), [7.0, 0.0])
    tip = r.tip
    np.testing.assert_allclose(r.sensor, tip[:2] + 0.01 * np.array([np.cos(tip[2]),
                                                                    np.sin(tip[2])]), atol=1e-15)


def test_tension_bias_subtracts_from_measured():
    """tension_offset: the arm receives the measured tension minus the bias (never < 0)."""
    biased = solve(PAPER.replace(tension_bias=0.5), [7.5, 0.2])
    plain = solve(PAPER, [7.0, 0.0])
    np.testing.assert_allclose(biased.tip, plain.tip, atol=1e-13)


@pytest.mark.parametrize('name', sorted(EFFECTS))
def test_every_effect_is_neutral_at_null_and_acts_otherwise(name):
    """Each registered effect names a field whose default is its null value, and it acts."""
    effect = EFFECTS[name]
    if len(effect.components) > 1:
        pytest.skip('multi-parameter, sensor-side: test/test_controller_data.py')
    effect, = effect.components     # a planar arm's one parameter (base_tilt: angle_rad)
    assert effect.value(PAPER) == effect.null
    lo, hi = effect.bounds
    on = effect.apply(PAPER, hi)
    assert effect.value(on) == hi and lo <= effect.null < hi
    if effect.kind in ('clock', 'history'):
        return  # acts on stamps or the tension series only (analysis.recording.predict)
    a, b = solve(PAPER, [6.0, 0.0]), solve(on, [6.0, 0.0])
    assert np.linalg.norm(a.sensor - b.sensor) > 1e-4


def test_out_of_calibrated_range_warns():
    """Laws evaluated outside their calibrated range flag the result."""
    assert solve(PAPER, [7.0, 0.0]).warnings == ()
    r = solve(PAPER, [20.0, 10.0])
    assert r.ok and r.out_of_range and 'calibrated' in r.warnings[0]


def test_non_convergence_is_a_status_not_a_shape():
    """A solve that runs out of iterations reports it and returns no shape."""
    r = solve(PAPER.replace(max_iterations=1), [9.0, 0.0])
    assert r.status == Status.NOT_CONVERGED and not r.ok
    assert np.all(np.isnan(r.x)) and np.all(np.isnan(r.tip))
    assert 'not_converged' in r.message


def test_nonphysical_compression_is_reported():
    """An axial force beyond AE / 2 leaves no real stretch (lambda^2 <= 0): NONPHYSICAL."""
    soft = PAPER.replace(ae=StiffnessLaw.constant(5.0))
    r = solve(soft, [4.0, 0.0])
    assert r.status == Status.NONPHYSICAL and np.all(np.isnan(r.y))
    batch = solve(soft, [[4.0, 0.0], [1.0, 0.0]])
    assert list(batch.status) == [Status.NONPHYSICAL, Status.OK]
    assert np.isfinite(batch.tip[1]).all()
    # The reference method reports the same status instead of failing.
    reference = solve(soft, [4.0, 0.0], method='functional')
    assert reference.status == Status.NONPHYSICAL and np.all(np.isnan(reference.y))


@pytest.mark.parametrize('tensions,fragment', [
    ([-1.0, 0.0], 'non-negative'), ([np.nan, 0.0], 'finite'), ([np.inf, 1.0], 'finite'),
    ([1.0, 2.0, 3.0], 'shape'), (5.0, 'shape'), ([[1.0, -0.1]], 'non-negative'),
])
def test_bad_tensions_raise(tensions, fragment):
    """Non-finite, negative or misshapen tensions raise ValueError with a clear reason."""
    with pytest.raises(ValueError, match=fragment):
        solve(PAPER, tensions)


def test_bad_directions_and_method_raise():
    """Directions other than +1/-1 and unknown methods are rejected."""
    with pytest.raises(ValueError, match='directions'):
        solve(PAPER, [1.0, 0.0], directions=[0, 1])
    with pytest.raises(ValueError, match='method'):
        solve(PAPER, [1.0, 0.0], method='magic')


@pytest.mark.parametrize('field,value', [
    ('length', 0.0), ('length', -0.1), ('length', math.nan), ('tendon_offset', 0.0),
    ('mass', -1.0), ('mass', math.inf), ('gravity', (9.81,)), ('gravity', (math.nan, 0.0)),
    ('nodes', 2), ('nodes', 7.0), ('nodes', True), ('tolerance', 0.0), ('max_iterations', 0),
    ('mu', -0.1), ('payload_mass', -0.01), ('base_tilt', 4.0), ('ei_scale', 0.0),
    ('sensor_offset', 2.0), ('time_offset', math.nan), ('tension_bias', 'a'),
    ('direction_threshold', -1.0), ('ei', 0.03), ('ae', StiffnessLaw.constant(-5.0)),
])
def test_bad_parameters_name_the_field(field, value):
    """Every invalid parameter raises ValueError naming the field."""
    with pytest.raises(ValueError, match=field):
        PAPER.replace(**{field: value})


def test_bad_stiffness_laws():
    """Laws need finite coefficients and an ordered, non-negative range."""
    with pytest.raises(ValueError, match='coefficients'):
        StiffnessLaw(())
    with pytest.raises(ValueError, match='coefficients'):
        StiffnessLaw((1.0, math.nan))
    with pytest.raises(ValueError, match='calibrated_range'):
        StiffnessLaw((1.0,), (5.0, 1.0))


def test_points_between_nodes_are_fourth_order():
    """Hermite interpolation between nodes matches a fine solve to O(h^4)."""
    arc = np.linspace(0.0, PAPER.length, 37)
    exact = solve(PAPER.replace(nodes=1201), [9.0, 1.0]).points_at(arc)
    errors = [np.abs(solve(PAPER.replace(nodes=n), [9.0, 1.0]).points_at(arc) - exact).max()
              for n in (9, 17, 33)]
    assert errors[-1] < 1e-8
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10   # ~16 for h^4
    coarse = solve(PAPER, [[9.0, 1.0], [3.0, 0.0]])
    at_nodes = coarse.points_at(coarse.X)
    np.testing.assert_allclose(at_nodes[..., 0], coarse.x, atol=1e-15)
    assert at_nodes.shape == (2, PAPER.nodes, 2)


def test_a_bend_too_tight_for_the_grid_is_unresolved_not_a_shape():
    """
    A root on which RK4's (cos, sin) left the unit circle is UNRESOLVED; OK shapes are right.

    At 2 % of the paper's stiffness the 16-node grid cannot follow some bends. Such roots
    were OK with the tip up to 16 mm from a 321-node solve. Now every OK shape lies within
    0.5 mm of the fine one, the others say UNRESOLVED (solve and Jacobian alike), and more
    nodes resolve them.
    """
    from softarm_model.model.jacobian import jacobian
    soft = PAPER.replace(ei_scale=0.02)
    fine = soft.replace(nodes=321)
    coarse = solve(soft, [1.0, 7.3])
    assert coarse.status == Status.UNRESOLVED and np.all(np.isnan(coarse.y))
    assert 'unresolved (a bend too tight for 16 nodes: raise nodes)' in coarse.message
    assert solve(fine, [1.0, 7.3]).ok
    assert not jacobian(soft, np.array([1.0, 7.3])).ok
    assert jacobian(fine, np.array([1.0, 7.3])).ok
    tensions = np.random.default_rng(0).uniform(0.0, 12.0, size=(60, 2))
    batch, reference = solve(soft, tensions), solve(fine, tensions)
    ok = batch.status == Status.OK
    assert 0 < ok.sum() < ok.size and np.all(reference.status == Status.OK)
    assert Status.UNRESOLVED in set(batch.status[~ok])
    assert np.max(np.abs(batch.tip[ok, :2] - reference.tip[ok, :2])) < 0.5e-3
