"""The names users and data depend on (CONTRACT.md), defined once; plain strings, no ROS."""
import re

NODE_NAME = 'softarm_shape'
BASE_FRAME = 'softarm_base'
TIP_FRAME = 'softarm_tip'                 # TF child of BASE_FRAME, from the tip_pose solve
TENDON_NAMES = ('tendon_1', 'tendon_2')   # the planar default; a params file names its own

# The node's topics, relative to its namespace.
NODE_TENSIONS = 'tendon_tensions'
NODE_SHAPE = 'shape'
NODE_TIP_POSE = 'tip_pose'

# The launch's namespace (launch/shape.launch.xml): bags record the node's topics under it.
NAMESPACE = '/softarm'

# Topics of a recorded bag.
TENSIONS = f'{NAMESPACE}/{NODE_TENSIONS}'
TRACKER = '/tracker/tip_pose'
MARKERS = '/tracker/markers'
SHAPE = f'{NAMESPACE}/{NODE_SHAPE}'
TIP_POSE = f'{NAMESPACE}/{NODE_TIP_POSE}'
TIP_ERROR = f'{NAMESPACE}/tip_error'


def topic_name_problem(name):
    """Return why ``name`` is not a valid ROS 2 topic name (rcl's rules), or None if it is."""
    if not name:
        return 'is empty'
    bad = sorted(set(re.sub(r'[A-Za-z0-9_/~{}]', '', name)))
    if bad:
        return (f'has {" ".join(map(repr, bad))}: only letters, digits, _, /, ~ and {{}} '
                f'are allowed')
    if name.endswith('/'):
        return 'ends with /'
    if '//' in name:
        return 'has // (an empty token)'
    if '~' in name[1:] or name.startswith('~') and name[:2] != '~/' and name != '~':
        return '~ may only start the name, alone or followed by /'
    if re.search(r'[{}]', re.sub(r'\{(node|ns|namespace)\}', '', name)):
        return 'has a { or } outside {node}, {ns} and {namespace}'
    if re.search(r'(^|/)[0-9]', name):
        return 'has a token starting with a digit'
    return None
