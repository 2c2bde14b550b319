"""
Benchmark the shape node across two processes: tensions in, tip_pose out, end to end.

Starts ``shape_node`` (the installed entry point) with each params file (default
config/softarm.yaml) as a second process, publishes JointState tensions (one per tendon of
the file) from this process at each rate, and times each ``tip_pose`` from the publish (its
input's stamp, echoed) to its receipt here. Prints, per file and rate: latency p50 / p99 /
max, outputs per input, latency at the start and the end of the run (a backlog would show
as growth), the node's CPU use (also per input it received: the load-independent cost of one
input) and its own solve time. Run:

    .venv/bin/python benchmarks/bench_node_latency.py                  # 60 s per rate
    .venv/bin/python benchmarks/bench_node_latency.py --duration 10 --rates 1000
    .venv/bin/python benchmarks/bench_node_latency.py --three --rates 1000   # 3 tendons

``--three`` runs config/i_support_3t.yaml (three tendons, the 3-D model) after the planar
file, which is the baseline of the same run.
"""
import argparse
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from softarm_model.model import from_ros_parameters, read_ros_parameters
from softarm_model.ros.locate import find_executable

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ECHO = os.path.join(ROOT, 'benchmarks', 'echo_node.py')
TOPICS = ('tendon_tensions', 'tip_pose', 'shape', 'shape_markers', '/diagnostics')


def node_command(prefix, extra, exe=None, config=None):
    """Return the command line of the node under test, its topics under ``prefix``."""
    if exe == ECHO:
        cmd = [sys.executable, ECHO]
    else:
        exe = exe or find_executable('shape_node')
        cmd = [exe] if exe else [sys.executable, '-m', 'softarm_model.ros.node']
    config = config or os.path.join(ROOT, 'config', 'softarm.yaml')
    cmd += ['--ros-args', '--params-file', config]
    for topic in TOPICS:
        cmd += ['-r', f'{topic}:={prefix}/{topic.lstrip("/")}']
    for item in extra:
        cmd += ['-p', item]
    return cmd


def cpu_seconds(pid):
    """Return user + system CPU seconds of process ``pid`` (Linux /proc)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Bench(Node):
    """Publisher of tensions and listener of tip_pose and diagnostics."""

    def __init__(self, prefix, publisher_qos, tendon_names=('tendon_1', 'tendon_2')):
        """Create the publisher and the subscriptions under ``prefix``."""
        # Lean on purpose: no parameter services or rosout, so this process's own executor
        # overhead (it shares the two cores with the node) stays small.
        super().__init__('bench_node_latency', start_parameter_services=False,
                         enable_rosout=False)
        reliability = ReliabilityPolicy.get_from_short_key(publisher_qos)
        self.pub = self.create_publisher(
            JointState, f'{prefix}/tendon_tensions',
            QoSProfile(depth=10, reliability=reliability, history=HistoryPolicy.KEEP_LAST))
        listen = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(PoseStamped, f'{prefix}/tip_pose', self.on_tip, listen,
                                 raw=True)
        self.create_subscription(DiagnosticArray, f'{prefix}/diagnostics', self.on_diag, 10)
        self.latencies = []          # (receipt ns, latency ns)
        self.diagnostics = []
        self.clock = self.get_clock()
        self.names = list(tendon_names)

    def on_tip(self, data):
        """Record the latency from the echoed input stamp (CDR header.stamp) to now."""
        now = self.clock.now().nanoseconds
        sec, nanosec = struct.unpack_from('<iI', data, 4)
        self.latencies.append((now, now - (sec * 1_000_000_000 + nanosec)))

    def on_diag(self, msg):
        """Keep the node's solver and input diagnostics, merged per message."""
        values = {}
        for status in msg.status:
            if status.name.endswith((': solver', ': input')):
                values.update({kv.key: kv.value for kv in status.values})
        if values:
            self.diagnostics.append(values)

    def publish_tensions(self, t):
        """Publish slowly varying tensions (a pair: as before; more: phases 2 pi k / n)."""
        n = len(self.names)
        if n == 2:
            efforts = [4.0 + 3.0 * math.sin(math.pi * t), 1.0 + 0.5 * math.cos(math.pi * t)]
        else:
            efforts = [3.0 + 2.5 * math.sin(math.pi * t + 2.0 * math.pi * k / n)
                       for k in range(n)]
        msg = JointState(name=self.names, effort=efforts)
        msg.header.stamp = self.clock.now().to_msg()
        self.pub.publish(msg)


def run_rate(bench, executor, rate, duration, node_pid):
    """Publish at ``rate`` Hz for ``duration`` s; return the figures."""
    bench.latencies.clear()
    start_counts = bench.diagnostics[-1] if bench.diagnostics else {}
    bench.diagnostics.clear()
    period = 1.0 / rate
    counts = {}

    def publish_steadily():
        # A steady controller in its own thread (sleeping releases the GIL, so the
        # listener below wakes only for messages): a missed slot is dropped, not sent late.
        sent = slot = 0
        start = time.perf_counter()
        while True:
            due = start + slot * period
            now = time.perf_counter()
            if now - start >= duration:
                break
            if now < due:
                time.sleep(due - now)
                continue
            slot += 1 + int((now - due) / period)
            bench.publish_tensions(now - start)
            sent += 1
        counts.update(sent=sent, slots=slot)

    cpu0, wall0, own0 = cpu_seconds(node_pid), time.monotonic(), time.process_time()
    publisher = threading.Thread(target=publish_steadily)
    publisher.start()
    while publisher.is_alive():
        executor.spin_once(timeout_sec=0.05)
    sent, slot = counts['sent'], counts['slots']
    end = time.perf_counter() + 0.2
    while time.perf_counter() < end:
        executor.spin_once(timeout_sec=0.01)
    wall = time.monotonic() - wall0
    cpu = (cpu_seconds(node_pid) - cpu0) / wall
    own = (time.process_time() - own0) / wall
    lat = np.array([v for _, v in bench.latencies], dtype=float) * 1e-6     # ms
    if not lat.size:
        return {'rate': rate, 'sent': sent, 'received': 0, 'slots': slot}
    k = max(1, lat.size // 10)
    solve_ms = [float(d['solve time mean [ms]']) for d in bench.diagnostics
                if d.get('solve time mean [ms]', 'nan') != 'nan']
    end_counts = bench.diagnostics[-1] if bench.diagnostics else {}
    node = {key: int(end_counts.get(key, 0)) - int(start_counts.get(key, 0))
            for key in ('received', 'published', 'superseded (newer input waiting)')}
    return {'rate': rate, 'sent': sent, 'received': int(lat.size), 'slots': slot,
            'p50': float(np.percentile(lat, 50)), 'p99': float(np.percentile(lat, 99)),
            'max': float(lat.max()), 'first10_p50': float(np.median(lat[:k])),
            'last10_p50': float(np.median(lat[-k:])), 'last10_max': float(lat[-k:].max()),
            'node_cpu': cpu, 'bench_cpu': own,
            'cpu_per_input_ms': cpu * wall / node['received'] * 1e3 if node['received'] else
            math.nan,
            'solve_ms': float(np.mean(solve_ms)) if solve_ms else math.nan, 'node': node}


def run_config(config, args, prefix, env, exe=None):
    """Start the node on ``config``, run every rate; return (results, exit code, names)."""
    values = read_ros_parameters(config)
    names = values.get('tendon_names') or from_ros_parameters(values).tendon_names
    proc = subprocess.Popen(node_command(prefix, args.params, exe or args.exe, config), env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    bench = Bench(prefix, args.publisher_qos, names)
    executor = SingleThreadedExecutor()
    executor.add_node(bench)
    results = []
    code = None
    try:
        deadline = time.monotonic() + 30.0
        while not bench.latencies and time.monotonic() < deadline:   # node up and answering
            bench.publish_tensions(0.0)
            executor.spin_once(timeout_sec=0.1)
            if proc.poll() is not None:
                print(proc.stderr.read(), file=sys.stderr)
                return None, proc.returncode, names
        if not bench.latencies:
            print('the node did not answer within 30 s', file=sys.stderr)
            return None, None, names
        run_rate(bench, executor, 100.0, 1.0, proc.pid)                   # settle
        for rate in args.rates:
            results.append(run_rate(bench, executor, rate, args.duration, proc.pid))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait()
        executor.shutdown()
        bench.destroy_node()
    return results, code, names


def print_results(results):
    """Print one row per rate (and the node's own counts)."""
    print(f'{"rate Hz":>8} {"inputs":>7} {"out/in":>7} {"p50 ms":>7} {"p99 ms":>7} '
          f'{"max ms":>7} {"p50 first/last 10% ms":>22} {"node CPU":>9} {"bench CPU":>9} '
          f'{"solve ms":>9} {"node CPU ms/input":>18}')
    for r in results:
        if not r['received']:
            print(f'{r["rate"]:8.0f} {r["sent"]:7d}  no output received')
            continue
        print(f'{r["rate"]:8.0f} {r["sent"]:7d} {r["received"] / r["sent"]:7.3f} '
              f'{r["p50"]:7.3f} {r["p99"]:7.3f} {r["max"]:7.2f} '
              f'{r["first10_p50"]:>10.3f} / {r["last10_p50"]:<9.3f} '
              f'{100 * r["node_cpu"]:8.0f}% {100 * r["bench_cpu"]:8.0f}% '
              f'{r["solve_ms"]:9.3f} {r["cpu_per_input_ms"]:18.3f}')
        node = r['node']
        print(f'{"":8} node diagnostics over the run (to the last 1 s report): received '
              f'{node["received"]}, published {node["published"]}, skipped for a newer input '
              f'{node["superseded (newer input waiting)"]}')
        if r['slots'] > r['sent']:
            print(f'{"":8} (this process missed {r["slots"] - r["sent"]} of {r["slots"]} '
                  f'publish slots; they were dropped, not sent late)')


def main():
    """Start the node per params file, run each rate, print a table; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='seconds per rate')
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0],
                        help='input rates [Hz]')
    parser.add_argument('--config', nargs='+', default=[os.path.join('config', 'softarm.yaml')],
                        help='params files, one node run each (default: config/softarm.yaml)')
    parser.add_argument('--three', action='store_true',
                        help='also run config/i_support_3t.yaml (three tendons, 3-D)')
    parser.add_argument('--domain-id', type=int, default=60 + os.getpid() % 20,
                        help='ROS_DOMAIN_ID for both processes')
    parser.add_argument('--publisher-qos', choices=('reliable', 'best_effort'),
                        default='reliable', help='reliability of the tension publisher')
    parser.add_argument('--exe', help='node executable (default: the installed shape_node)')
    parser.add_argument('--no-baseline', action='store_true',
                        help='skip the baseline run of benchmarks/echo_node.py (rclpy alone)')
    parser.add_argument('-p', dest='params', action='append', default=[],
                        metavar='NAME:=VALUE', help='extra node parameter (repeatable)')
    args = parser.parse_args()
    configs = [(c, None) for c in args.config]
    if args.three:
        configs.append((os.path.join('config', 'i_support_3t.yaml'), None))
    if not args.no_baseline:     # the floor: rclpy and DDS with no work, in the same run
        configs.insert(0, (configs[0][0], ECHO))

    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    rclpy.init(domain_id=args.domain_id)
    runs = []
    try:
        for i, (config, exe) in enumerate(configs):
            path = config if os.path.isabs(config) else os.path.join(ROOT, config)
            load_before = ', '.join(f'{v:.2f}' for v in os.getloadavg())
            results, code, names = run_config(path, args, f'/bench_{os.getpid()}_{i}', env,
                                              exe)
            if results is None:
                return 1
            load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
            runs.append((config, exe, results, code, names, load_before, load))
    finally:
        rclpy.try_shutdown()
    for config, exe, results, code, names, load_before, load in runs:
        label = 'BASELINE benchmarks/echo_node.py (rclpy alone, no solve)' if exe == ECHO \
            else 'shape_node'
        print(f'{label} latency, publish -> tip_pose receipt, two processes, '
              f'{args.duration:g} s per rate, {os.cpu_count()} cores (load average before: '
              f'{load_before}, after: {load}), publisher {args.publisher_qos}, node from '
              f'{config} ({len(names)} tendons {list(names)}) '
              f'{" ".join(args.params)}'.rstrip())
        print_results(results)
        print(f'node exit code on SIGINT: {code}')
        print()
    return 0


if __name__ == '__main__':
    sys.exit(main())
