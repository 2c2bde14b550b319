"""
Benchmark the node's live loop: CPU per tension input and latency, estimator off and on.

Two ``shape_node`` processes in the same run, one after the other, on the same params file:
``off`` (``online.parameters`` empty, no tracker publishing) and ``on``
(``online.parameters: [ei_scale]``, this process publishing ``/tracker/tip_pose`` at
``--tracker-rate`` Hz: the node's newest tip pose with 0.5 mm noise, stamped as the input it
answers). Both serve ``tip_pose_cov`` (this process subscribes it in both runs, so both
compute it: open loop from the load-cell noise, online with the estimates' covariance too),
so the ratio is the estimator's own cost. Tensions go in at each rate as in
bench_node_latency.py; printed side by side: latency p50 / p99, node CPU per tension input
and the ratio on / off. Run:

    .venv/bin/python benchmarks/bench_node_online.py                 # 30 s per rate
    .venv/bin/python benchmarks/bench_node_online.py --duration 15 --rates 100 --repeats 4
    .venv/bin/python benchmarks/bench_node_online.py --duration 20 --rates 1000
"""
import argparse
import os
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_node_latency import Bench, node_command, ROOT, run_rate  # noqa: E402,I100,I202


class OnlineBench(Bench):
    """Bench that also publishes tracker poses at the node's newest tip (with noise)."""

    def __init__(self, prefix, tracker_rate):
        """Publish tensions and, if ``tracker_rate`` > 0, tracker poses under ``prefix``."""
        super().__init__(prefix, 'reliable')
        self.tracker_period = 1.0 / tracker_rate if tracker_rate > 0 else None
        self.tracker = self.create_publisher(
            PoseStamped, f'{prefix}/tracker/tip_pose',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST))
        self.last_tip = None
        self.create_subscription(PoseStamped, f'{prefix}/tip_pose', self.on_tip_msg,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.covs = 0                               # heard, so the node computes it
        self.create_subscription(PoseWithCovarianceStamped, f'{prefix}/tip_pose_cov',
                                 self.on_cov, 10)
        self.next_tracker = 0.0
        self.sent_tracker = 0
        self.rng = np.random.default_rng(0)

    def on_cov(self, msg):
        """Count tip_pose_cov messages."""
        self.covs += 1

    def on_tip_msg(self, msg):
        """Keep the newest tip pose."""
        self.last_tip = msg

    def publish_tensions(self, t):
        """Publish tensions; every tracker period also a tracker pose."""
        super().publish_tensions(t)
        tip = self.last_tip
        if self.tracker_period is None or tip is None or time.perf_counter() < self.next_tracker:
            return
        self.next_tracker = time.perf_counter() + self.tracker_period
        msg = PoseStamped()
        msg.header = tip.header
        noise = self.rng.normal(0.0, 5e-4, 2)
        msg.pose.position.x = tip.pose.position.x + noise[0]
        msg.pose.position.y = tip.pose.position.y + noise[1]
        msg.pose.orientation = tip.pose.orientation
        self.tracker.publish(msg)
        self.sent_tracker += 1


def run_node(label, config, args, prefix, env, extra):
    """Start the node, run every rate; return the results."""
    cmd = node_command(prefix, extra, config=config) + \
        ['-r', f'/tracker/tip_pose:={prefix}/tracker/tip_pose',
         '-r', f'/tracker/markers:={prefix}/tracker/markers',
         '-r', f'tip_pose_cov:={prefix}/tip_pose_cov']
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    bench = OnlineBench(prefix, args.tracker_rate if label == 'on' else 0.0)
    executor = SingleThreadedExecutor()
    executor.add_node(bench)
    results = []
    try:
        deadline = time.monotonic() + 120.0
        while not bench.latencies and time.monotonic() < deadline:
            bench.publish_tensions(0.0)
            executor.spin_once(timeout_sec=0.1)
            if proc.poll() is not None:
                print(proc.stderr.read(), file=sys.stderr)
                return None
        run_rate(bench, executor, 100.0, 2.0, proc.pid)       # settle (and the tracker starts)
        for rate in args.rates:
            sent, covs = bench.sent_tracker, bench.covs
            result = run_rate(bench, executor, rate, args.duration, proc.pid)
            result['tracker_sent'] = bench.sent_tracker - sent
            result['cov_hz'] = (bench.covs - covs) / args.duration
            results.append(result)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        executor.shutdown()
        bench.destroy_node()
    return results


def main():
    """Run the node with the estimator off, then on; print the side-by-side table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=30.0, help='seconds per rate')
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0],
                        help='tension input rates [Hz]')
    parser.add_argument('--tracker-rate', type=float, default=50.0, help='tracker rate [Hz]')
    parser.add_argument('--config', default=os.path.join(ROOT, 'config', 'softarm.yaml'))
    parser.add_argument('--domain-id', type=int, default=60 + os.getpid() % 20)
    parser.add_argument('--repeats', type=int, default=1,
                        help='pairs of runs (off, then on) to take the median ratio of')
    args = parser.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    rclpy.init(domain_id=args.domain_id)
    pairs = []
    load_before = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    try:
        for repeat in range(args.repeats):      # off, on, off, on, ...: the load drifts
            runs = {}
            for i, (label, extra) in enumerate((('off', []),
                                                ('on', ['online.parameters:=[ei_scale]']))):
                runs[label] = run_node(label, args.config, args,
                                       f'/bench_online_{os.getpid()}_{repeat}_{i}', env, extra)
                if runs[label] is None:
                    return 1
            pairs.append(runs)
    finally:
        rclpy.try_shutdown()
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    print(f'shape_node estimator off vs on (ei_scale, tracker {args.tracker_rate:g} Hz), '
          f'{args.duration:g} s per rate, {args.repeats} pair(s) off/on, {os.cpu_count()} cores, '
          f'load average before {load_before}, after {load}; config '
          f'{os.path.relpath(args.config, ROOT)}')
    print(f'{"rate Hz":>8} | {"p50 ms off/on":>15} | {"p99 ms off/on":>15} | '
          f'{"out/in off/on":>13} | {"CPU ms/input off/on":>20} | {"ratio":>5} | '
          f'{"tracker sent":>12} | {"cov Hz off/on":>13}')
    ratios = {}
    for runs in pairs:
        for off, on in zip(runs['off'], runs['on']):
            if not off.get('received') or not on.get('received'):
                print(f'{off["rate"]:8.0f} | no output received')
                continue
            ratio = on['cpu_per_input_ms'] / off['cpu_per_input_ms']
            ratios.setdefault(off['rate'], []).append(ratio)
            print(f'{off["rate"]:8.0f} | {off["p50"]:6.3f} / {on["p50"]:6.3f} | '
                  f'{off["p99"]:6.3f} / {on["p99"]:6.3f} | '
                  f'{off["received"] / off["sent"]:5.3f}/{on["received"] / on["sent"]:5.3f} | '
                  f'{off["cpu_per_input_ms"]:8.3f} / {on["cpu_per_input_ms"]:8.3f} | '
                  f'{ratio:5.2f} | {on["tracker_sent"]:12d} | '
                  f'{off["cov_hz"]:5.1f} / {on["cov_hz"]:5.1f}')
    for rate, values in ratios.items():
        print(f'{rate:8.0f} Hz: CPU ratio on / off, median of {len(values)}: '
              f'{float(np.median(values)):.2f} (range {min(values):.2f}-{max(values):.2f})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
