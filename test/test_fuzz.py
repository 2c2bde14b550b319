"""
Property-based fuzzing (hypothesis, bounded example counts).

The bag reader on mutated real MCAP bytes, the params loaders, the node's input gate
against the bag reader's, and the solvers over stiffness and tensions.

Properties: a bad input is a ValueError (CLI) or a one-line problem (node), never another
exception; the message account always adds up; the gate's verdict is the bag reader's; an
OK shape is the arm's to the grid's error, or its status says UNRESOLVED.
"""
import dataclasses
import math
import os
import shutil
import tempfile

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from softarm_model.analysis.simulate import hold_profile, simulate
from softarm_model.bag import cdr, read_recording, Topic, write_recording
from softarm_model.bag.recording_io import _tensions, TENSIONS
from softarm_model.model import ArmParams, load_params, MODEL_PARAMETER_NAMES, solve
from softarm_model.model.inputs import check_tension_sample, REASONS, RejectedInput, verdict
from softarm_model.model.params import FIELD_LOCAL
import yaml

FAST = settings(max_examples=int(os.environ.get('SOFTARM_FUZZ_EXAMPLES', '300')),
                deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
START = 1767225600.0
I_SUPPORT_3T = os.path.join(os.path.dirname(__file__), '..', 'config', 'i_support_3t.yaml')
SOROMOX = os.path.join(os.path.dirname(__file__), '..', 'config', 'soromox.yaml')


@pytest.fixture(scope='module')
def workdir():
    """Yield a scratch directory shared by the examples of this module."""
    path = tempfile.mkdtemp(prefix='softarm_fuzz_')
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope='module')
def mcap_bytes(workdir):
    """Return the bytes of a small real bag's .mcap."""
    stamps, tensions = hold_profile(np.array([1.0, 6.0]), hold_s=0.5, ramp_s=0.5)
    rec = simulate(ArmParams(), stamps, tensions, seed=2, start_time=START, markers=2)
    bag = write_recording(rec, os.path.join(workdir, 'source'), compression=None)
    mcap = next(os.path.join(bag, f) for f in os.listdir(bag) if f.endswith('.mcap'))
    with open(mcap, 'rb') as stream:
        return stream.read()


def _check_account(account):
    assert account['used'] + sum(account['rejected'].values()) == account['read']
    for part in account['topics'].values():
        assert part['used'] + sum(part['rejected'].values()) == part['read']
    assert set(account['rejected']) <= set(REASONS)


mutations = st.lists(st.one_of(
    st.tuples(st.just('flip'), st.integers(0, 10 ** 9), st.integers(1, 255)),
    st.tuples(st.just('zeros'), st.integers(0, 10 ** 9), st.integers(1, 4096)),
    st.tuples(st.just('cut'), st.integers(0, 10 ** 9), st.just(0))), min_size=1, max_size=4)


def _mutate(data, steps):
    data = bytearray(data)
    for kind, where, arg in steps:
        if not data:
            break
        at = where % len(data)
        if kind == 'flip':
            data[at] ^= arg
        elif kind == 'zeros':
            data[at:at + arg] = bytes(min(arg, len(data) - at))
        else:
            del data[at:]
    return bytes(data)


@FAST
@given(steps=mutations, salvage=st.booleans())
def test_bag_reader_on_mutated_mcap_bytes(mcap_bytes, workdir, steps, salvage):
    path = os.path.join(workdir, 'mutated.mcap')
    with open(path, 'wb') as stream:
        stream.write(_mutate(mcap_bytes, steps))
    try:
        recording, account = read_recording(path, salvage=salvage)
    except ValueError as err:
        assert str(err) and '\n' not in str(err).strip()[:1]
        return
    _check_account(account)
    assert np.all(np.diff(recording.tension_stamps) > 0)
    assert np.all(np.isfinite(recording.tensions))


# --- params ---------------------------------------------------------------------------

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)
keys = st.sampled_from(sorted({name.split('.')[0] for name in MODEL_PARAMETER_NAMES}) +
                       ['lenght', 'coefficients', 'calibrated_range', 'frame_id'])
documents = st.one_of(
    values,
    st.dictionaries(st.sampled_from(['softarm_shape', '/**', 'other']), st.one_of(
        values, st.fixed_dictionaries({'ros__parameters': st.dictionaries(
            keys, values, max_size=5)})), max_size=2))


@FAST
@given(doc=documents)
def test_node_params_file_check_never_raises(workdir, doc):
    from softarm_model.ros.node import params_file_problem
    path = os.path.join(workdir, 'fuzz.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(doc, stream)
    problem = params_file_problem(['--ros-args', '--params-file', path])
    assert isinstance(problem, str) and '\n' not in problem
    if not problem:
        load_params(path)           # what the node accepts, the CLI loader accepts


@FAST
@given(doc=documents)
def test_cli_params_loader_raises_value_errors_only(workdir, doc):
    path = os.path.join(workdir, 'cli.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(doc, stream)
    try:
        params = load_params(path)
    except ValueError as err:
        assert '\n' not in str(err).strip()    # one line, naming the field
        assert str(err)
        return
    assert isinstance(params, ArmParams)


@FAST
@given(text=st.text(max_size=60))
def test_params_loaders_on_arbitrary_text(workdir, text):
    from softarm_model.ros.node import params_file_problem
    path = os.path.join(workdir, 'text.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(text)
    assert '\n' not in params_file_problem(['--params-file', path])


# --- the input gate -------------------------------------------------------------------

TENDONS = ('tendon_1', 'tendon_2')
names = st.lists(st.sampled_from(TENDONS + ('elbow', '')), max_size=4)
efforts = st.lists(st.one_of(st.floats(-1.0, 12.0), st.floats(allow_nan=True),
                             st.sampled_from([-0.15, -0.1500001, 0.0, -0.0, 1e300])),
                   max_size=4)
stamps = st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1))


@FAST
@given(samples=st.lists(st.tuples(names, efforts, st.integers(0, 3), stamps), min_size=1,
                        max_size=20),
       tolerance=st.sampled_from([0.0, 0.05, 0.15]))
def test_gate_verdicts_equal_the_bag_readers(samples, tolerance):
    payloads, expected = [], []
    for n, e, positions, (sec, nsec) in samples:
        payloads.append(cdr.encode('sensor_msgs/msg/JointState', {
            'header': {'stamp': {'sec': sec, 'nanosec': nsec}, 'frame_id': ''},
            'name': n, 'position': [0.0] * positions, 'velocity': [], 'effort': e}))
        expected.append(verdict(n, e, TENDONS, tolerance, stamp=(sec, nsec),
                                other_lengths=(positions, 0)))
        try:
            tensions, _ = check_tension_sample(n, e, TENDONS, tolerance, stamp=(sec, nsec),
                                               other_lengths=(positions, 0))
        except RejectedInput as err:
            assert err.reason in REASONS and err.reason == expected[-1]
            continue
        assert tensions.shape == (2,) and np.all(np.isfinite(tensions))
        assert np.all(tensions >= 0.0) and expected[-1] == ''
        assert all(math.isclose(max(v, 0.0), t) for v, t in
                   zip([e[n.index(name)] for name in TENDONS], tensions))
    topic = Topic(TENSIONS, 'sensor_msgs/msg/JointState', list(range(len(payloads))),
                  payloads)
    assert list(_tensions(topic, TENDONS, tolerance).reasons) == expected


SPATIAL = load_params(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(
    __file__))), 'config', 'i_support_3t.yaml'))


@FAST
@given(stiffness=st.floats(0.01, 2.0), spatial=st.booleans(),
       tensions=st.lists(st.floats(0.0, 15.0), min_size=3, max_size=3))
def test_every_ok_shape_is_the_arms_to_the_grid_error(stiffness, spatial, tensions):
    """
    Whatever the stiffness and tensions, an OK solve is the arm's shape, not the grid's.

    Its tip lies within 1 mm of the same solve on an eight times finer grid (when that one
    converges). A root the grid cannot follow says UNRESOLVED instead, in one line.
    """
    params = (SPATIAL if spatial else ArmParams()).replace(ei_scale=stiffness)
    tensions = tensions if spatial else tensions[:2]
    result = solve(params, tensions)
    if not result.ok:
        assert result.message.count('\n') == 0 and 'solves failed' in result.message
        return
    fine = solve(params.replace(nodes=8 * params.nodes), tensions)
    if fine.ok:
        assert np.linalg.norm(np.subtract(result.sensor, fine.sensor)) <= 1e-3


FAR = settings(max_examples=max(10, FAST.max_examples // 5), deadline=None, derandomize=True)


@pytest.mark.parametrize('config', ['softarm.yaml', 'i_support_3t.yaml'])
@FAR
@given(target=st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=3,
                       max_size=3))
def test_inverse_answers_any_finite_target_with_a_status(config, target):
    """Any finite goal, up to 1e308 m: never an exception, tensions in bounds, honest distance."""
    from softarm_model.model.inverse import inverse, InverseStatus, TensionBounds
    params = load_params(os.path.join(os.path.dirname(__file__), '..', 'config', config))
    answer = inverse(params, target if params.spatial else target[:2])
    assert answer.status in tuple(InverseStatus)
    if answer.status != InverseStatus.FAILED:
        bounds = TensionBounds.for_params(params)
        assert np.all(answer.tensions >= bounds.lower - 1e-9)
        assert np.all(answer.tensions <= bounds.upper + 1e-9)
        tip = np.array([answer.tip[k] for k in ('x', 'y', 'z') if k in answer.tip])
        goal = np.array(target[:tip.size], dtype=float)
        scale = max(1.0, float(np.max(np.abs(goal))))
        with np.errstate(over='ignore'):    # beyond 1.8e308 m the honest distance is inf
            want = scale * float(np.linalg.norm((tip - goal) / scale))
        assert math.isclose(answer.distance, want, rel_tol=1e-9, abs_tol=1e-9)


@FAST
@given(name=st.sampled_from(sorted(FIELD_LOCAL)),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 200),
                       st.booleans(), st.none(), st.text(max_size=3)),
       spatial=st.booleans())
def test_field_local_replace_equals_a_full_rebuild(name, value, spatial):
    """ArmParams.replace of one field-local scalar: the same params or the same error."""
    base = load_params(I_SUPPORT_3T) if spatial else ArmParams()
    try:
        expected = dataclasses.replace(base, **{name: value})
    except ValueError as err:
        with pytest.raises(ValueError) as got:
            base.replace(**{name: value})
        assert str(got.value) == str(err)
        return
    fast = base.replace(**{name: value})
    assert fast == expected and hash(fast) == hash(expected)
    assert fast.__dict__ == expected.__dict__


@FAST
@given(name=st.sampled_from(['youngs_modulus', 'density', 'ei_law', 'ae_law']),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 200),
                       st.lists(st.floats(-1.0, 2.0), max_size=3), st.none(),
                       st.text(max_size=3)))
def test_body_replace_equals_a_full_rebuild(name, value):
    """Body.replace of a law or the material, then ArmParams.replace: as a full rebuild."""
    base = load_params(SOROMOX)
    try:
        expected = dataclasses.replace(base, body=dataclasses.replace(base.body,
                                                                      **{name: value}))
    except ValueError as err:
        with pytest.raises(ValueError) as got:
            base.replace(body=base.body.replace(**{name: value}))
        assert str(got.value) == str(err)
        return
    fast = base.replace(body=base.body.replace(**{name: value}))
    assert fast == expected and hash(fast) == hash(expected)
    assert fast.body.__dict__ == expected.body.__dict__


def test_a_body_of_another_shape_is_checked_against_the_arm():
    """A new body whose radii change is checked in full: a tendon outside it is refused."""
    base = load_params(SOROMOX)
    thin = dataclasses.replace(base.body, radius=(0.005, 0.004, 0.003))
    with pytest.raises(ValueError, match='larger than the body radius'):
        base.replace(body=thin)
