"""The node's plain-Python parts without ROS: parameter table, input gate, diagnostics."""
import subprocess
import sys

import numpy as np
import pytest
from softarm_model.model import ArmParams, from_ros_parameters, MODEL_PARAMETER_NAMES
from softarm_model.model.inputs import check_tension_sample, RejectedInput
from softarm_model.model.params import NODE_KEYS
from softarm_model.ros import diagnostics
from softarm_model.ros.gate import InputGate, REJECT_REASONS
from softarm_model.ros.parameters import (coerce, declarations, NODE_PARAMETERS, proposal,
                                          Settings, SPECS, STARTUP_NAMES, TABLE)

SEC = 1_000_000_000
NOW = 1_000_000 * SEC


def _gate(**settings):
    logged = []
    gate = InputGate(Settings(**settings), lambda *args: logged.append(args))
    return gate, logged


def _js(gate, tensions, stamp_ns, names=('tendon_1', 'tendon_2'), now=NOW):
    return gate.joint_state(names, tensions, divmod(stamp_ns, SEC), now)


class Recorder:
    """A publisher stand-in that keeps what the parts publish (a real list, no mock)."""

    def __init__(self, listeners=1):
        self.sent = []
        self.listeners = listeners

    def publish(self, data):
        self.sent.append(data)

    def get_subscription_count(self):
        return self.listeners


def test_the_parts_import_no_ros():
    code = ('import sys; import softarm_model.ros.parameters, softarm_model.ros.gate, '
            'softarm_model.ros.diagnostics; '
            'print(sorted({m.split(".")[0] for m in sys.modules}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    for ros in ('rclpy', 'rcl_interfaces', 'diagnostic_msgs', 'sensor_msgs', 'std_msgs'):
        assert f"'{ros}'" not in out, ros


def test_table_declares_each_parameter_once_and_settings_has_one_field_per_row():
    names = [spec.name for spec in TABLE]
    assert len(names) == len(set(names)) == len(NODE_PARAMETERS)
    assert set(names) == set(NODE_KEYS) - {'use_sim_time', 'start_type_description_service'}
    assert list(Settings.__dataclass_fields__) == [s.field for s in TABLE] + ['tendon_count']
    assert set(STARTUP_NAMES) == {s.name for s in TABLE if s.startup}
    assert {'tendon_topics', 'diagnostics_period', 'goals.enabled'} <= set(STARTUP_NAMES)
    every = [spec.name for spec in declarations()]
    assert every == list(MODEL_PARAMETER_NAMES) + names
    tendons = ['a', 'b', 'c']
    assert next(s for s in declarations(tendons) if s.name == 'tendon_names').default == tendons
    defaults = Settings()
    for spec in TABLE:
        value = getattr(defaults, spec.field)
        assert (list(value) if isinstance(value, tuple) else value) == spec.default, spec.name


@pytest.mark.parametrize('name, bad, words', [
    ('path_points', -1, '[0, 2000]'),
    ('markers.max_rate', -0.5, 'markers.max_rate must be in'),
    ('negative_tolerance', float('nan'), 'negative_tolerance'),
    ('qos.input.reliability', 'sometimes', "one of ('reliable', 'best_effort')"),
    ('qos.output.depth', 0, 'qos.output.depth'),
    ('stamp_reset_count', 2.5, 'must be a int'),
    ('markers.enabled', 1, 'must be a bool'),
    ('frame_id', '', 'frame_id must not be empty'),
    ('path_points', 1, 'path_points must be 0 or >= 2'),
    ('tendon_names', ['a', 'a'], '2 distinct non-empty names'),
])
def test_settings_refuse_values_outside_the_table_naming_the_field(name, bad, words):
    with pytest.raises(ValueError) as err:
        Settings.from_values({name: bad})
    assert words in str(err.value)


def test_coercion_is_lossless_only():
    assert coerce('double', 0) == 0.0 and isinstance(coerce('double', 0), float)
    assert coerce('double', '1e-10') == 1e-10
    assert coerce('double', True) is True                   # a bool is not a number here
    assert coerce('double_array', [1, 2]) == [1.0, 2.0]
    assert coerce('double_array', '[0.5, 2]') == [0.5, 2.0]
    assert coerce('double_array', '[true]') == '[true]'
    assert coerce('double', 'abc') == 'abc'                 # left for the validator
    assert Settings.from_values({'markers.max_rate': 5}).markers_max_rate == 5.0


def test_startup_parameters_take_only_their_current_value():
    values = {spec.name: spec.default for spec in TABLE}
    assert proposal(values, [('qos.input.depth', 1)])['qos.input.depth'] == 1
    with pytest.raises(ValueError, match='qos.input.depth is read at startup only'):
        proposal(values, [('qos.input.depth', 5)])
    with pytest.raises(ValueError, match='frame_id cannot be unset'):
        proposal(values, [('frame_id', None)])
    with pytest.raises(ValueError, match='tendons.names is read at startup only'):
        proposal(values, [('tendons.names', ['a'])], frozenset({'tendons.names'}))
    assert proposal(values, [('mu', 0.2), ('unknown', 3)])['mu'] == 0.2
    assert 'unknown' not in proposal(values, [('unknown', 3)])


def test_gate_uses_the_one_input_contract_and_counts_every_reason():
    gate, _ = _gate()
    cases = [
        ((1.0, 2.0), ('tendon_1',), 'length_mismatch'),
        ((1.0, 2.0), ('tendon_1', 'tendon_1'), 'duplicate_name'),
        ((1.0, 2.0), ('tendon_1', 'x'), 'unknown_name'),
        ((1.0,), ('tendon_1',), 'missing_name'),
        ((np.nan, 2.0), ('tendon_1', 'tendon_2'), 'non_finite'),
        ((-0.2, 2.0), ('tendon_1', 'tendon_2'), 'negative'),
    ]
    for k, (tensions, names, reason) in enumerate(cases):
        assert _js(gate, tensions, NOW - SEC + k, names) is None
        with pytest.raises(RejectedInput) as err:
            check_tension_sample(names, tensions, ('tendon_1', 'tendon_2'), 0.15)
        assert err.value.reason == reason
        assert gate.rejected[reason] == 1
    assert gate.joint_state(('tendon_1', 'tendon_2'), (1.0, 2.0), (0, 0), NOW) is None
    assert gate.joint_state(('tendon_1', 'tendon_2'), (1.0, 2.0), (-1, 0), NOW) is None
    assert gate.rejected['unstamped'] == gate.rejected['invalid_stamp'] == 1
    tensions, stamp = _js(gate, (2.0, -0.1), NOW)           # noise at slack reads as 0
    assert tensions.tolist() == [2.0, 0.0] and stamp == NOW
    assert gate.counts == {'received': 9, 'accepted': 1, 'time_resets': 0}
    assert set(gate.rejected) == set(REJECT_REASONS)
    assert sum(gate.rejected.values()) == 8


def test_gate_future_stamps_are_rejected_not_adopted():
    gate, _ = _gate()
    assert _js(gate, (1.0, 0.0), NOW - SEC) is not None
    assert _js(gate, (1.0, 0.0), NOW + 2 * SEC) is None       # beyond the 1 s tolerance
    assert gate.rejected['stamp_future'] == 1
    assert _js(gate, (2.0, 0.0), NOW - SEC // 2) is not None  # so later good ones go on
    assert _js(gate, (2.0, 0.0), NOW + SEC // 2) is not None  # within the tolerance
    off, _ = _gate(stamp_future_tolerance=0.0)
    assert _js(off, (1.0, 0.0), NOW + 10 ** 6 * SEC) is not None
    nosim, _ = _gate()
    assert _js(nosim, (1.0, 0.0), NOW, now=0) is not None     # sim time not started


def test_gate_backwards_stamps_and_reanchoring():
    gate, logged = _gate(stamp_reset_count=3, stamp_jump=1.0)
    assert _js(gate, (1.0, 0.0), NOW) is not None
    assert _js(gate, (1.0, 0.0), NOW - 1000) is None           # reordered: rejected
    assert _js(gate, (1.0, 0.0), NOW - 900) is None
    assert gate.rejected['stamp_backwards'] == 2
    assert _js(gate, (1.0, 0.0), NOW - 800) is not None        # third in a row: new line
    assert gate.counts['time_resets'] == 1 and gate.last_stamp_ns == NOW - 800
    assert logged[-1][:2] == ('warning', None)                 # not throttled away
    assert _js(gate, (1.0, 0.0), NOW - 3600 * SEC) is not None  # a jump: at once
    assert gate.counts['time_resets'] == 2 and logged[-1][1] == 'time_jump'
    assert _js(gate, (1.0, 0.0), NOW - 3600 * SEC + 1) is not None
    assert gate.rejected['stamp_backwards'] == 2 and gate.counts['accepted'] == 4


def test_gate_float_topics_answer_once_every_tendon_is_known():
    gate, _ = _gate(tendon_topics=('a', 'b'))
    assert gate.tension(0, 3.0, NOW) is None                   # tendon 2 unknown yet
    assert gate.counts['accepted'] == 1
    assert gate.tension(1, float('inf'), NOW) is None
    assert gate.rejected['non_finite'] == 1
    tensions, stamp = gate.tension(1, -0.1, NOW + 5)
    assert tensions.tolist() == [3.0, 0.0] and stamp == NOW + 5
    assert gate.tension(0, 4.0, NOW + 6)[0].tolist() == [4.0, 0.0]
    assert gate.counts == {'received': 4, 'accepted': 3, 'time_resets': 0}
    low, high = gate.tension_range
    assert low.tolist() == [3.0, 0.0] and high.tolist() == [4.0, 0.0]


def _parts(**settings):
    from softarm_model.ros.publisher import Outputs, ShapePublisher
    gate, logged = _gate(**settings)
    params = ArmParams()
    outputs = Outputs(Recorder(), Recorder(0), Recorder())
    publisher = ShapePublisher(params, gate.settings, outputs, lambda *a: logged.append(a))
    return gate, publisher, diagnostics.Diagnostics(gate, publisher), params, logged


def test_diagnostics_of_a_period_count_what_happened():
    gate, publisher, diag, params, _ = _parts()
    solver, inputs, model, qos, internal = diag.statuses(NOW, gate.settings, params)
    assert (solver.level, solver.message) == (diagnostics.OK, 'no input yet')
    assert (inputs.level, inputs.message) == (diagnostics.OK, 'no valid input yet')
    assert model.values['model'] == 'planar' and qos.level == diagnostics.OK
    assert (internal.level, internal.values) == (diagnostics.OK, {'internal_error': 0})
    for k, tensions in enumerate(((2.0, 0.0), (3.0, 1.0), (np.nan, 0.0))):
        taken = _js(gate, tensions, NOW + k)
        if taken is not None:
            publisher.solve_and_publish(taken[0], publisher.directions(taken[0]), NOW + k)
    solver, inputs, model, qos, _ = diag.statuses(NOW + 10 ** 6, gate.settings, params)
    assert solver.level == diagnostics.OK and solver.message == 'converged'
    v = solver.values
    assert (v['solves in period'], v['solved'], v['published'], v['failed']) == (2, 2, 2, 0)
    assert v['superseded (newer input waiting)'] == 0
    assert v['tendon_1 tension [N]'] == 3.0 and v['tendon_2 direction'] == 'pulling'
    assert v['tendon_1 tension range in period [N]'] == [2.0, 3.0]
    assert inputs.level == diagnostics.WARN
    assert inputs.message == 'rejected 1 inputs in the last period'
    assert inputs.values['rejected non_finite'] == 1 and inputs.values['accepted'] == 2
    assert abs(inputs.values['input age [s]'] - (10 ** 6 - 1) * 1e-9) < 1e-12
    assert len(publisher.outputs.tip.sent) == 2
    assert publisher.outputs.shape.sent == []             # nobody listens: not built
    assert len(publisher.outputs.markers.sent) == 1       # 30 Hz at most
    solver, inputs, _, _, _ = diag.statuses(NOW + 2 * 10 ** 6, gate.settings, params)
    assert solver.values['solves in period'] == 0 and 'tension range' not in str(solver.values)
    assert inputs.values['rejected in period'] == 0 and inputs.level == diagnostics.OK


def test_diagnostics_report_a_failed_solve_and_the_model_range():
    gate, publisher, diag, params, logged = _parts()
    params1 = from_ros_parameters({'max_iterations': 1})
    publisher.retune(params1, gate.settings)
    taken = _js(gate, (6.0, 0.0), NOW)
    assert not publisher.solve_and_publish(taken[0], publisher.directions(taken[0]), NOW)
    solver, _, model, _, _ = diag.statuses(NOW, gate.settings, params1)
    assert solver.level == diagnostics.ERROR and 'solve failed in the last period' in \
        solver.message
    assert publisher.outputs.tip.sent == [] and logged[-1][:2] == ('error', 'solve_failed')
    high = params.ei.calibrated_range[1] * 3
    publisher.retune(params, gate.settings)
    taken = _js(gate, (high, 0.0), NOW + 1)
    assert publisher.solve_and_publish(taken[0], publisher.directions(taken[0]), NOW + 1)
    _, _, model, _, _ = diag.statuses(NOW + 1, gate.settings, params)
    assert model.level == diagnostics.WARN
    assert model.values['outside calibrated range (solves)'] == 1


def test_qos_incompatibility_rules():
    assert diagnostics.incompatibility(('reliable', 'volatile'), ('best_effort', 'volatile')) \
        == ''
    assert 'best-effort publisher' in diagnostics.incompatibility(
        ('best_effort', 'volatile'), ('reliable', 'volatile'))
    assert 'transient-local subscription' in diagnostics.incompatibility(
        ('reliable', 'volatile'), ('reliable', 'transient_local'))
    status = diagnostics.qos([('/shape', '/viewer', 'x')])
    assert status.level == diagnostics.WARN and status.values == {'/shape <-> /viewer': 'x'}
    assert SPECS['qos.output.durability'].value_range == ('volatile', 'transient_local')


def test_newest_answers_the_last_of_a_burst_once_a_pass_brings_none():
    from softarm_model.ros.gate import Newest
    answered, triggers = [], []
    newest = Newest(answered.append)
    newest.trigger = lambda: triggers.append(len(answered))
    newest.take()                                   # executor pass 1: one input
    assert newest.offer('a') is False and triggers == [0]
    for item in 'bc':                               # pass 2: two more, then the guard
        newest.take()
        assert newest.offer(item) is True
    newest.on_guard()
    assert answered == [] and triggers == [0, 0]    # more came: look again next pass
    newest.take()                                   # pass 3: an invalid one (not offered)
    newest.on_guard()
    assert answered == [] and len(triggers) == 3
    newest.on_guard()                               # pass 4: nothing new: the newest
    assert answered == ['c'] and len(triggers) == 3
    newest.take()                                   # a lone input: answered a pass later
    assert newest.offer('d') is False
    newest.on_guard()
    assert answered == ['c', 'd']
    newest.on_guard()                               # a stray guard answers nothing
    assert answered == ['c', 'd']
