"""examples/tip_controller.py closes the loop against a simulated arm (shape_node processes)."""
import json
import os
import signal
import subprocess
import sys

from installed import executable
from node_helpers import CONFIG, ROOT, ros_env, unique_namespace
import numpy as np
from softarm_model.model import load_params, solve
from softarm_model.model.inverse import inverse

EXE = executable('shape_node')
EXAMPLE = os.path.join(ROOT, 'examples', 'tip_controller.py')


def test_controller_converges_on_a_plant_the_model_does_not_match(tmp_path):
    """
    The model node (nominal params, goals on) gives the feedforward and the Jacobian; the plant.

    The plant is a second shape_node with a 20 g tip payload the model does not know. The
    controller must end with the plant's tip on the goal to 1e-6 m, which the feedforward
    alone misses by millimetres.
    """
    plant_file = tmp_path / 'plant.yaml'
    plant_file.write_text('/**:\n  ros__parameters:\n    payload_mass: 0.02\n')
    model_params = load_params(CONFIG)
    plant_params = model_params.replace(payload_mass=0.02)
    goal = solve(plant_params, [6.0, 0.5]).tip[:2]
    feedforward = inverse(model_params, goal).tensions
    assert np.hypot(*(solve(plant_params, feedforward).tip[:2] - goal)) > 1e-3

    ns = unique_namespace()
    env = ros_env()
    # The plant's file uses the /** key: a plain node-name key misses a namespaced node.
    model = [EXE, '--ros-args', '--params-file', CONFIG, '-p', 'goals.enabled:=true',
             '-r', f'__ns:={ns}', '-r', f'/diagnostics:={ns}/diagnostics']
    plant = [EXE, '--ros-args', '--params-file', CONFIG, '--params-file', str(plant_file),
             '-r', f'__ns:={ns}/plant', '-r', f'tendon_tensions:={ns}/tendon_tensions',
             '-r', f'/diagnostics:={ns}/plant/diagnostics']
    controller = [sys.executable, EXAMPLE, '--x', repr(float(goal[0])),
                  '--y', repr(float(goal[1])), '--timeout', '60', '--ros-args',
                  '-r', f'__ns:={ns}', '-r', f'measured_tip:={ns}/plant/tip_pose']
    procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for cmd in (model, plant)]
    try:
        out = subprocess.run(controller, env=env, capture_output=True, text=True,
                             timeout=120)
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            proc.wait(timeout=30)
    assert out.returncode == 0, out.stdout + out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result['converged'] and result['steps'] > 3, result
    tensions = [result['tensions']['tendon_1'], result['tensions']['tendon_2']]
    assert np.hypot(*(solve(plant_params, tensions).tip[:2] - goal)) <= 1e-6
    assert np.hypot(*(np.array(result['tip']) - goal)) <= 1e-6
