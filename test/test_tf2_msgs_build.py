"""
tf2_msgs built by scripts/make_tf2_msgs.py: a real TFMessage crosses a real /tf topic.

The build script is run first (it returns at once when the build is in place); when it
reports that this machine cannot build tf2_msgs (exit status 3) the test is skipped with
its reason. A publisher process and a subscriber process, in a domain of their own and
with discovery kept on localhost, exchange one TFMessage over rclpy.
"""
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, 'scripts', 'make_tf2_msgs.py')
DOMAIN_ID = 40 + os.getpid() % 40
TOPIC = f'/tf_build_check_{os.getpid()}'

PUBLISHER = f"""
import time
import rclpy
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage
rclpy.init()
n = rclpy.create_node('tf2_msgs_pub')
p = n.create_publisher(TFMessage, '{TOPIC}', 10)
m = TFMessage()
t = TransformStamped()
t.header.frame_id = 'base'
t.child_frame_id = 'a'
t.transform.translation.x = 0.25
t.transform.rotation.w = 1.0
m.transforms = [t]
p.publish(m)
print('ok', flush=True)
deadline = time.monotonic() + 30.0
while time.monotonic() < deadline:
    p.publish(m)
    rclpy.spin_once(n, timeout_sec=0.1)
"""

SUBSCRIBER = f"""
import rclpy
from tf2_msgs.msg import TFMessage
rclpy.init()
n = rclpy.create_node('tf2_msgs_sub')
got = []
n.create_subscription(TFMessage, '{TOPIC}', got.append, 10)
print('ready', flush=True)
while not got:
    rclpy.spin_once(n, timeout_sec=0.1)
t = got[0].transforms[0]
print('received', type(got[0]).__module__, len(got[0].transforms), t.header.frame_id,
      t.child_frame_id, t.transform.translation.x, t.transform.rotation.w, flush=True)
"""


def _env():
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')


@pytest.fixture(scope='module')
def built():
    """Run the build script (quick when built); skip when it cannot build here."""
    run = subprocess.run([sys.executable, SCRIPT], capture_output=True, text=True,
                         timeout=600)
    if run.returncode == 3:
        pytest.skip(f'make_tf2_msgs.py cannot build tf2_msgs here: {run.stderr.strip()}')
    assert run.returncode == 0, run.stdout + run.stderr


def test_tf_message_crosses_processes(built):
    """A TFMessage published in one process arrives, field for field, in another."""
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER], env=_env(),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pub = None
    try:
        assert sub.stdout.readline().strip() == 'ready', sub.stderr.read()
        pub = subprocess.Popen([sys.executable, '-c', PUBLISHER], env=_env(),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert pub.stdout.readline().strip() == 'ok', pub.stderr.read()
        out, err = sub.communicate(timeout=30)
        assert sub.returncode == 0, err
        assert out.split() == ['received', 'tf2_msgs.msg._tf_message', '1', 'base', 'a',
                               '0.25', '1.0'], out + err
    finally:
        for proc in (sub, pub):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.communicate()
