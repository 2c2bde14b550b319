"""
Benchmark the Jacobian and the inverse against scipy least_squares over solve, in one run.

Prints median times of: a solve alone; the Jacobian with its solve (``jacobian``) and the
fused Newton-with-tangents call the inverse uses (``PoseModel``); one inverse cold and
warm-started from the previous goal of a slow tip trajectory; and, measured the same way,
``scipy.optimize.least_squares`` (trf, bounds, finite-difference Jacobian) over ``solve``.
Every answer's round-trip error ``|solve(T) - target|`` and the CPU time per call (process
time, which load inflates less than wall clock) are printed beside it. A second
table does the same for the 3-tendon 3-D arm (config/i_support_3t.yaml: tip (x, y, z),
``SpatialPoseModel``). Run:

    .venv/bin/python benchmarks/bench_inverse.py
"""
import argparse
import os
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
from timing import load_line, timed


def main():
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--goals', type=int, default=200, help='goals per case')
    parser.add_argument('--goals3d', type=int, default=100, help='goals per 3-D case')
    parser.add_argument('--node-seconds', type=float, default=5.0,
                        help='seconds of 200 Hz goals to an in-process node (0: skip)')
    args = parser.parse_args()

    params = ArmParams(mu=0.05)
    rng = np.random.default_rng(0)
    cold_tensions = np.column_stack([rng.uniform(0.2, 10.0, args.goals),
                                     np.full(args.goals, 0.2)])
    swap = rng.random(args.goals) < 0.5
    cold_tensions[swap] = cold_tensions[swap][:, ::-1]
    # A slow sweep (200 Hz control: 5 ms apart), tendon 1 from 2 N to 8 N and back.
    s = np.linspace(0.0, 2 * np.pi, args.goals)
    sweep = np.column_stack([5.0 + 3.0 * np.sin(s), 0.2 + 0.8 * (1 - np.cos(s))])
    print(f'planar, 2 tendons, {args.goals} goals; {load_line()}')
    warm_targets = table(params, cold_tensions, sweep, PoseModel, 2,
                         'PoseModel: Newton + tangents')
    spatial(args.goals3d)
    if args.node_seconds > 0:
        node_goals(params, warm_targets, args.node_seconds)
    print(f'after the run: {load_line()}')


def spatial(goals):
    """Print the same table for the 3-tendon 3-D arm (tip x, y, z)."""
    path = os.path.join(os.path.dirname(__file__), '..', 'config', 'i_support_3t.yaml')
    params = load_params(path).replace(mu=0.05)
    rng = np.random.default_rng(1)
    # Targets reachable with at most two tendons above the pretension (and some with three).
    cold_tensions = rng.uniform(0.2, 10.0, (goals, 3))
    idle = rng.integers(0, 3, goals)
    cold_tensions[np.arange(goals) % 2 == 0, idle[np.arange(goals) % 2 == 0]] = 0.2
    s = np.linspace(0.0, 2 * np.pi, goals)
    sweep = np.column_stack([3.0 + 2.0 * np.sin(s), 3.0 + 2.0 * np.cos(s),
                             np.full(goals, 0.5)])
    print(f'\n3-D, 3 tendons (i_support_3t.yaml), {goals} goals; {load_line()}')
    table(params, cold_tensions, sweep, SpatialPoseModel, 3,
          'SpatialPoseModel: solve + tangents')


def table(params, cold_tensions, sweep, model_type, dims, model_label):
    """
    Time solve, jacobian, the pose model and inverse (cold, warm) against scipy; print it.

    Targets are the tips (first ``dims`` coordinates) of ``cold_tensions`` and of the slow
    ``sweep``; returns the sweep's targets.
    """
    bounds = TensionBounds.for_params(params, 0.2, 10.0)
    lo, hi = bounds.lower, bounds.upper
    cold_targets = solve(params, cold_tensions).tip[:, :dims]
    warm_targets = solve(params, sweep).tip[:, :dims]
    # Compile everything (numba caches on disk).
    jacobian(params, cold_tensions[0])
    inverse(params, cold_targets[0], bounds=bounds)
    model = model_type(params)
    model(cold_tensions[0])

    def error(targets, tensions):
        tips = solve(params, np.asarray(tensions)).tip[:, :dims]
        return float(np.max(np.linalg.norm(tips - targets, axis=1)))

    def answers(found, targets):
        reached = sum(a.status == InverseStatus.REACHED for a in found)
        return (f'{reached}/{len(found)} REACHED, max err '
                f'{error(targets, [a.tensions for a in found]):.1e} m')

    def fused(t):
        model.m0 = float('nan')
        return model(t)

    def residual(t, q):
        return solve(params, t).tip[:dims] - q

    def scipy_inverse(q, x0):
        return least_squares(residual, x0, bounds=(lo, hi), args=(q,), xtol=1e-12,
                             ftol=1e-12, gtol=1e-12).x

    state = {'previous': inverse(params, warm_targets[0], bounds=bounds), 'x': sweep[0]}

    def warm(q):
        state['previous'] = inverse(params, q, bounds=bounds, initial=state['previous'])
        return state['previous']

    def sp_warm(q):
        state['x'] = scipy_inverse(q, np.clip(state['x'], lo, hi))
        return state['x']

    t_solve, cpu_solve, _ = timed(lambda t: solve(params, t), cold_tensions)
    rows = [('solve (cold)', t_solve, cpu_solve, '')]
    for name, fn in (('jacobian incl. its solve', lambda t: jacobian(params, t)),
                     (model_label, fused)):
        rows.append((name, *timed(fn, cold_tensions)[:2], ''))
    t_cold, cpu, found = timed(lambda q: inverse(params, q, bounds=bounds), cold_targets)
    rows.append(('inverse cold', t_cold, cpu, answers(found, cold_targets)))
    t_warm, cpu, found = timed(warm, warm_targets[1:])
    rows.append(('inverse warm (previous goal)', t_warm, cpu,
                 answers(found, warm_targets[1:])))
    t_sp_cold, cpu, found = timed(lambda q: scipy_inverse(q, 0.5 * (lo + hi)), cold_targets)
    rows.append(('scipy least_squares cold', t_sp_cold, cpu,
                 f'max err {error(cold_targets, found):.1e} m'))
    t_sp_warm, cpu, found = timed(sp_warm, warm_targets[1:])
    rows.append(('scipy least_squares warm', t_sp_warm, cpu,
                 f'max err {error(warm_targets[1:], found):.1e} m'))
    print(f'{"case":36s} {"median":>10s} {"CPU/call":>10s} {"vs solve":>9s}  answers')
    for name, seconds, cpu, note in rows:
        print(f'{name:36s} {seconds * 1e3:7.3f} ms {cpu * 1e3:7.3f} ms '
              f'{seconds / t_solve:8.2f}x  {note}')
    print(f'inverse speed-up over scipy: cold {t_sp_cold / t_cold:.1f}x, '
          f'warm {t_sp_warm / t_warm:.1f}x; 200 Hz budget 5 ms per goal')
    return warm_targets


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
          f'answered ({counts["superseded"]} superseded by a newer goal), goal-to-setpoint '
          f'p50 {np.percentile(lat, 50):.2f} ms, '
          f'p99 {np.percentile(lat, 99):.2f} ms, max {lat[-1]:.2f} ms '
          f'(one thread runs both the node and the probe)')
    executor.shutdown()
    probe.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    main()
