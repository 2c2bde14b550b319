"""
Benchmark the Jacobian and the inverse against scipy least_squares over solve, in one run.

Prints median times of: a solve alone; the Jacobian with its solve (``jacobian``) and the
fused Newton-with-tangents call the inverse uses (``PoseModel``); one inverse cold and
warm-started from the previous goal of a slow tip trajectory; and, measured the same way,
``scipy.optimize.least_squares`` (trf, bounds, finite-difference Jacobian) over ``solve``.
Every answer's round-trip error ``|solve(T) - target|`` is printed beside it. A second
table does the same for the 3-tendon 3-D arm (config/i_support_3t.yaml: tip (x, y, z),
``SpatialPoseModel``). Run:

    .venv/bin/python benchmarks/bench_inverse.py
"""
import argparse
import os
import statistics
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from scipy.optimize import least_squares
from sensor_msgs.msg import JointState
from softarm_model.model import ArmParams, load_params, solve
from softarm_model.model.inverse import inverse, InverseStatus, TensionBounds
from softarm_model.model.jacobian import jacobian, PoseModel, SpatialPoseModel
from softarm_model.ros import convert as ros_convert
from softarm_model.ros.node import ShapeNode


def timed(fn, items):
    """Return (median seconds per call, list of results) of ``fn(item)`` over ``items``."""
    times, out = [], []
    for item in items:
        start = time.perf_counter()
        out.append(fn(item))
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main():
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--goals', type=int, default=200, help='goals per case')
    parser.add_argument('--goals3d', type=int, default=100, help='goals per 3-D case')
    parser.add_argument('--node-seconds', type=float, default=5.0,
                        help='seconds of 200 Hz goals to an in-process node (0: skip)')
    args = parser.parse_args()

    params = ArmParams(mu=0.05)
    bounds = TensionBounds.for_params(params, 0.2, 10.0)
    lo, hi = bounds.lower, bounds.upper
    rng = np.random.default_rng(0)
    cold_tensions = np.column_stack([rng.uniform(0.2, 10.0, args.goals),
                                     np.full(args.goals, 0.2)])
    swap = rng.random(args.goals) < 0.5
    cold_tensions[swap] = cold_tensions[swap][:, ::-1]
    cold_targets = solve(params, cold_tensions).tip[:, :2]
    # A slow sweep (200 Hz control: 5 ms apart), tendon 1 from 2 N to 8 N and back.
    s = np.linspace(0.0, 2 * np.pi, args.goals)
    sweep = np.column_stack([5.0 + 3.0 * np.sin(s), 0.2 + 0.8 * (1 - np.cos(s))])
    warm_targets = solve(params, sweep).tip[:, :2]
    # Compile everything (numba caches on disk).
    jacobian(params, [3.0, 1.0])
    inverse(params, cold_targets[0], bounds=bounds)
    model = PoseModel(params)
    model(np.array([3.0, 1.0]))

    rows = []
    t_solve, _ = timed(lambda t: solve(params, t), cold_tensions)
    rows.append(('solve (cold)', t_solve, '1.00x', ''))
    t_jac, _ = timed(lambda t: jacobian(params, t), cold_tensions)
    rows.append(('jacobian incl. its solve', t_jac, f'{t_jac / t_solve:.2f}x', ''))

    def fused(t):
        model.m0 = float('nan')
        return model(t)
    t_fused, _ = timed(fused, cold_tensions)
    rows.append(('PoseModel: Newton + tangents', t_fused, f'{t_fused / t_solve:.2f}x', ''))

    def error(targets, tensions):
        tips = solve(params, np.asarray(tensions)).tip[:, :2]
        return float(np.max(np.hypot(*(tips - targets).T)))

    t_cold, answers = timed(lambda q: inverse(params, q, bounds=bounds), cold_targets)
    reached = sum(a.status == InverseStatus.REACHED for a in answers)
    rows.append(('inverse cold', t_cold, f'{t_cold / t_solve:.1f}x',
                 f'{reached}/{len(answers)} REACHED, max err '
                 f'{error(cold_targets, [a.tensions for a in answers]):.1e} m'))
    state = {'previous': inverse(params, warm_targets[0], bounds=bounds)}

    def warm(q):
        state['previous'] = inverse(params, q, bounds=bounds, initial=state['previous'])
        return state['previous']
    t_warm, answers = timed(warm, warm_targets[1:])
    reached = sum(a.status == InverseStatus.REACHED for a in answers)
    rows.append(('inverse warm (previous goal)', t_warm, f'{t_warm / t_solve:.1f}x',
                 f'{reached}/{len(answers)} REACHED, max err '
                 f'{error(warm_targets[1:], [a.tensions for a in answers]):.1e} m'))

    def residual(t, q):
        return solve(params, t).tip[:2] - q

    def scipy_inverse(q, x0):
        return least_squares(residual, x0, bounds=(lo, hi), args=(q,), xtol=1e-12,
                             ftol=1e-12, gtol=1e-12).x
    t_sp_cold, answers = timed(lambda q: scipy_inverse(q, 0.5 * (lo + hi)), cold_targets)
    rows.append(('scipy least_squares cold', t_sp_cold, f'{t_sp_cold / t_solve:.1f}x',
                 f'max err {error(cold_targets, answers):.1e} m'))
    state['x'] = sweep[0]

    def sp_warm(q):
        state['x'] = scipy_inverse(q, np.clip(state['x'], lo, hi))
        return state['x']
    t_sp_warm, answers = timed(sp_warm, warm_targets[1:])
    rows.append(('scipy least_squares warm', t_sp_warm, f'{t_sp_warm / t_solve:.1f}x',
                 f'max err {error(warm_targets[1:], answers):.1e} m'))

    print(f'{"case":32s} {"median":>10s} {"vs solve":>9s}  answers')
    for name, seconds, ratio, note in rows:
        print(f'{name:32s} {seconds * 1e3:8.3f} ms {ratio:>9s}  {note}')
    print(f'inverse speed-up over scipy: cold {t_sp_cold / t_cold:.1f}x, '
          f'warm {t_sp_warm / t_warm:.1f}x; 200 Hz budget 5 ms per goal')
    spatial(args.goals3d)
    if args.node_seconds > 0:
        node_goals(params, warm_targets, args.node_seconds)


def spatial(goals):
    """Print the same table for the 3-tendon 3-D arm (tip x, y, z)."""
    path = os.path.join(os.path.dirname(__file__), '..', 'config', 'i_support_3t.yaml')
    params = load_params(path).replace(mu=0.05)
    bounds = TensionBounds.for_params(params, 0.2, 10.0)
    lo, hi = bounds.lower, bounds.upper
    rng = np.random.default_rng(1)
    # Targets reachable with at most two tendons above the pretension (and some with three).
    cold_tensions = rng.uniform(0.2, 10.0, (goals, 3))
    idle = rng.integers(0, 3, goals)
    cold_tensions[np.arange(goals) % 2 == 0, idle[np.arange(goals) % 2 == 0]] = 0.2
    cold_targets = solve(params, cold_tensions).tip[:, :3]
    s = np.linspace(0.0, 2 * np.pi, goals)
    sweep = np.column_stack([3.0 + 2.0 * np.sin(s), 3.0 + 2.0 * np.cos(s),
                             np.full(goals, 0.5)])
    warm_targets = solve(params, sweep).tip[:, :3]
    jacobian(params, [3.0, 1.0, 0.5])
    inverse(params, cold_targets[0], bounds=bounds)
    model = SpatialPoseModel(params)
    model(np.array([3.0, 1.0, 0.5]))

    rows = []
    t_solve, _ = timed(lambda t: solve(params, t), cold_tensions)
    rows.append(('solve (cold)', t_solve, '1.00x', ''))
    t_jac, _ = timed(lambda t: jacobian(params, t), cold_tensions)
    rows.append(('jacobian incl. its solve', t_jac, f'{t_jac / t_solve:.2f}x', ''))

    def fused(t):
        model.m0 = float('nan')
        return model(t)
    t_fused, _ = timed(fused, cold_tensions)
    rows.append(('SpatialPoseModel: solve + tangents', t_fused, f'{t_fused / t_solve:.2f}x',
                 ''))

    def error(targets, tensions):
        tips = solve(params, np.asarray(tensions)).tip[:, :3]
        return float(np.max(np.linalg.norm(tips - targets, axis=1)))

    t_cold, answers = timed(lambda q: inverse(params, q, bounds=bounds), cold_targets)
    reached = sum(a.status == InverseStatus.REACHED for a in answers)
    rows.append(('inverse cold', t_cold, f'{t_cold / t_solve:.1f}x',
                 f'{reached}/{len(answers)} REACHED, max err '
                 f'{error(cold_targets, [a.tensions for a in answers]):.1e} m'))
    state = {'previous': inverse(params, warm_targets[0], bounds=bounds)}

    def warm(q):
        state['previous'] = inverse(params, q, bounds=bounds, initial=state['previous'])
        return state['previous']
    t_warm, answers = timed(warm, warm_targets[1:])
    reached = sum(a.status == InverseStatus.REACHED for a in answers)
    rows.append(('inverse warm (previous goal)', t_warm, f'{t_warm / t_solve:.1f}x',
                 f'{reached}/{len(answers)} REACHED, max err '
                 f'{error(warm_targets[1:], [a.tensions for a in answers]):.1e} m'))

    def residual(t, q):
        return solve(params, t).tip[:3] - q

    def scipy_inverse(q, x0):
        return least_squares(residual, x0, bounds=(lo, hi), args=(q,), xtol=1e-12,
                             ftol=1e-12, gtol=1e-12).x
    t_sp_cold, answers = timed(lambda q: scipy_inverse(q, 0.5 * (lo + hi)), cold_targets)
    rows.append(('scipy least_squares cold', t_sp_cold, f'{t_sp_cold / t_solve:.1f}x',
                 f'max err {error(cold_targets, answers):.1e} m'))
    state['x'] = sweep[0]

    def sp_warm(q):
        state['x'] = scipy_inverse(q, np.clip(state['x'], lo, hi))
        return state['x']
    t_sp_warm, answers = timed(sp_warm, warm_targets[1:])
    rows.append(('scipy least_squares warm', t_sp_warm, f'{t_sp_warm / t_solve:.1f}x',
                 f'max err {error(warm_targets[1:], answers):.1e} m'))
    print(f'\n3-D, 3 tendons (i_support_3t.yaml), {goals} goals')
    print(f'{"case":36s} {"median":>10s} {"vs solve":>9s}  answers')
    for name, seconds, ratio, note in rows:
        print(f'{name:36s} {seconds * 1e3:8.3f} ms {ratio:>9s}  {note}')
    print(f'3-D inverse speed-up over scipy: cold {t_sp_cold / t_cold:.1f}x, '
          f'warm {t_sp_warm / t_warm:.1f}x')


def node_goals(params, targets, seconds, rate=200.0):
    """Drive an in-process shape_node with tip goals at ``rate`` Hz; print answers/latency."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=80 + os.getpid() % 20)
    ns = f'/bench{os.getpid()}'
    node = ShapeNode(namespace=ns, context=context,
                     parameter_overrides=[Parameter('goals.enabled', value=True),
                                          Parameter('mu', value=params.mu)])
    probe = Node('probe', namespace=ns, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    sent, latency = {}, []
    probe.create_subscription(
        JointState, 'tension_setpoint',
        lambda m: latency.append(time.perf_counter() - sent[ros_convert.stamp_to_ns(
            m.header.stamp)]), 100)
    pub = probe.create_publisher(PoseStamped, 'tip_goal', 100)
    while pub.get_subscription_count() == 0:
        executor.spin_once(timeout_sec=0.05)
    state = {'i': 0}

    def tick():
        q = targets[state['i'] % len(targets)]
        state['i'] += 1
        stamp = node.get_clock().now().nanoseconds
        sent[stamp] = time.perf_counter()
        pub.publish(ros_convert.pose_stamped_message(q[0], q[1], 0.0, stamp,
                                                     'softarm_base'))
    probe.create_timer(1.0 / rate, tick)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    for _ in range(50):
        executor.spin_once(timeout_sec=0.01)
    lat = np.sort(np.array(latency)) * 1e3
    counts = node._goals.counts
    print(f'node tip_goal at {rate:g} Hz for {seconds:g} s: {len(latency)}/{state["i"]} '
          f'answered ({counts["skipped"]} superseded by a newer goal), goal-to-setpoint '
          f'p50 {np.percentile(lat, 50):.2f} ms, '
          f'p99 {np.percentile(lat, 99):.2f} ms, max {lat[-1]:.2f} ms '
          f'(one thread runs both the node and the probe)')
    executor.shutdown()
    probe.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    main()
