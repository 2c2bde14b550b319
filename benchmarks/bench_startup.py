#!/usr/bin/env python3
"""
Start-up times with a warm numba cache, beside ``python -c pass`` measured in the same run.

Medians over ``--repeats`` fresh processes: ``softarm --help``, ``softarm solve --t1 7.43``
and ``shape_node`` from its start to its first ``tip_pose`` (a probe in this process sends
a tension every 10 ms until it hears one). Targets (issue 24, quiet machine): help
<= 0.5 s, solve <= 1.5 s, first output <= 3 s. Run:

    .venv/bin/python benchmarks/bench_startup.py [--repeats 5]
"""
import argparse
import os
import statistics
import subprocess
import sys
import time

from timing import load_line

BIN = os.path.dirname(sys.executable)
DOMAIN_ID = 80 + os.getpid() % 20


def command_seconds(argv, repeats):
    """Return the median wall time of running ``argv`` to its end."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def first_output_seconds(repeats):
    """Return the median time from starting shape_node to its first tip_pose."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    rclpy.init(domain_id=DOMAIN_ID)
    probe = rclpy.create_node('bench_startup_probe')
    executor = SingleThreadedExecutor()
    executor.add_node(probe)
    tips = []
    probe.create_subscription(PoseStamped, '/softarm/tip_pose', tips.append, 10)
    pub = probe.create_publisher(JointState, '/softarm/tendon_tensions', 10)
    times = []
    for _ in range(repeats):
        tips.clear()
        start = time.perf_counter()
        proc = subprocess.Popen([os.path.join(BIN, 'shape_node'), '--ros-args', '-r',
                                 '__ns:=/softarm'], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        while not tips:
            msg = JointState(name=['tendon_1', 'tendon_2'], effort=[3.0, 0.0])
            msg.header.stamp = probe.get_clock().now().to_msg()
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.01)
        times.append(time.perf_counter() - start)
        proc.terminate()
        proc.wait(timeout=30)
    probe.destroy_node()
    rclpy.shutdown()
    return statistics.median(times)


def main():
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--repeats', type=int, default=5)
    repeats = parser.parse_args().repeats
    softarm = os.path.join(BIN, 'softarm')
    baseline = command_seconds([sys.executable, '-c', 'pass'], repeats)
    rows = [('python -c pass (baseline)', baseline, '-'),
            ('softarm --help', command_seconds([softarm, '--help'], repeats), '0.5'),
            ('softarm solve --t1 7.43', command_seconds([softarm, 'solve', '--t1', '7.43'],
                                                        repeats), '1.5'),
            ('shape_node: start to first tip_pose', first_output_seconds(repeats), '3.0')]
    print(f'start-up, median of {repeats} fresh processes, warm numba cache; {load_line()}')
    print('| what | wall [s] | target [s] |')
    print('|---|---|---|')
    for what, seconds, target in rows:
        print(f'| {what} | {seconds:.2f} | {target} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
