#!/usr/bin/env python3
"""
Throughput of ``softarm play`` into a live shape_node, beside this machine's own baseline.

Plays the first N messages of bags/sweep_friction (default 6600: 66 s of the bag) at
``--rate`` times the recorded speed (default 10, 1 kHz) into a shape_node started with
reliable depth-1000 QoS both ways, as test/test_play.py does, and prints the answers per
second and per played message. The baseline, measured in the same run: the same tensions
solved one by one in this process, warm started as the node does, in answers per second.
The node answers the newest input waiting, so its rate is bounded by that baseline; the
ratio, not the absolute rate, compares machines. Run:

    .venv/bin/python benchmarks/bench_play.py [--messages 6600] [--rate 10]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from softarm_model.bag import read_recording
from softarm_model.model import ArmParams, save_params, solve
from softarm_model.model.inputs import NEGATIVE_TOLERANCE_N
from softarm_model.ros.harness import NodeRun

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BAG = os.path.join(ROOT, 'bags', 'sweep_friction')
DOMAIN_ID = 80 + os.getpid() % 20
PARAMS = ArmParams(mu=0.08)


def offline_rate(tensions):
    """Return the answers per second of one-by-one warm-started solves of ``tensions``."""
    previous = solve(PARAMS, tensions[0])
    start = time.perf_counter()
    for row in tensions:
        previous = solve(PARAMS, row, initial=previous if previous.ok else None)
    return len(tensions) / (time.perf_counter() - start)


def played_rate(messages, rate, folder):
    """Return (answers, seconds of playing) of the node for ``messages`` played at ``rate``."""
    params_file = os.path.join(folder, 'node.yaml')
    save_params(PARAMS, params_file, extra={
        'negative_tolerance': NEGATIVE_TOLERANCE_N, 'markers.enabled': False,
        'qos.input.reliability': 'reliable', 'qos.input.depth': 1000,
        'qos.output.reliability': 'reliable', 'qos.output.depth': 1000})
    run = NodeRun(params_file, DOMAIN_ID, os.path.join(folder, 'node.log'), label='bench')
    try:
        run.connect()
        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        start = time.monotonic()
        play = subprocess.Popen(
            [sys.executable, '-m', 'softarm_model.cli', 'play', BAG, '--topic',
             run.topics['tendon_tensions'], '--max-messages', str(messages), '--rate',
             str(rate)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        run.spin_until(lambda: play.poll() is not None, 600.0)
        seconds = time.monotonic() - start
        run.spin_until(lambda: False, 2.0)          # the last answers in flight
        if play.wait() != 0:
            raise SystemExit(f'softarm play failed: {play.stderr.read()}')
        return len(run.answers['tip_pose']), seconds
    finally:
        run.close()


def main():
    """Measure the baseline, then the node, and print both."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--messages', type=int, default=6600)
    parser.add_argument('--rate', type=float, default=10.0)
    args = parser.parse_args()
    recording, _ = read_recording(BAG)
    tensions = np.asarray(recording.tensions[:args.messages], dtype=float)
    baseline = offline_rate(tensions)
    with tempfile.TemporaryDirectory() as folder:
        answers, seconds = played_rate(args.messages, args.rate, folder)
    node = answers / seconds
    print(f'played {args.messages} messages at {args.rate:g}x '
          f'({args.messages / seconds:.0f} per s over {seconds:.1f} s)')
    print(f'node answers:       {answers} ({answers / args.messages:.1%} of played), '
          f'{node:.0f} per s')
    print(f'baseline (offline): {baseline:.0f} warm solves per s in this process')
    print(f'node / baseline:    {node / baseline:.2f}')


if __name__ == '__main__':
    main()
