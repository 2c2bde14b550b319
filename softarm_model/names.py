"""The names users and data depend on (CONTRACT.md), defined once; plain strings, no ROS."""

NODE_NAME = 'softarm_shape'
BASE_FRAME = 'softarm_base'
TENDON_NAMES = ('tendon_1', 'tendon_2')   # the planar default; a params file names its own

# The node's topics, relative to its namespace.
NODE_TENSIONS = 'tendon_tensions'
NODE_SHAPE = 'shape'
NODE_TIP_POSE = 'tip_pose'

# Topics of a recorded bag.
TENSIONS = '/softarm/tendon_tensions'
TRACKER = '/tracker/tip_pose'
MARKERS = '/tracker/markers'
SHAPE = '/softarm/shape'
TIP_POSE = '/softarm/tip_pose'
TIP_ERROR = '/softarm/tip_error'
