"""
ROS messages <-> plain arrays: the one place that knows both (pure functions, no node).

Inbound: a ``sensor_msgs/JointState`` (or one ``std_msgs/Float64`` per tendon) becomes a
tension array [N], or a ``RejectedInput`` naming the reason (``model.inputs``). Outbound:
a solved curve (arrays, or a ``SolveResult``) becomes ``nav_msgs/Path``,
``geometry_msgs/PoseStamped`` and ``visualization_msgs/MarkerArray``. Orientations are
the cross-section frame: a rotation by phi about z (MODEL.md), or for a 3-D result its
section quaternion (docs/model3d.md), positions then with z. Stamps are
``builtin_interfaces/Time`` or integer nanoseconds. The node and the bag tools share
these functions, so a replayed shape is built exactly like a live one.

Each outbound builder also has a ``*_cdr`` twin that returns the serialized message, built
by the one codec (``bag.cdr.Plan``: a cached template of the structure, numbers written in
place): ``Publisher.publish`` accepts those bytes as they are, and a bag writer can store
them. They are several times faster than building the Python message objects
(benchmarks/bench_codec.py); tests check their bytes against rclpy's serialization.
"""
import functools
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
import numpy as np
from softarm_model.bag import cdr
from softarm_model.model.inputs import (check_tension_sample, clip_noise, FUTURE_TOLERANCE_S,
                                        NEGATIVE_TOLERANCE_N, REASONS, RejectedInput,
                                        SAMPLE_REASONS, value_reasons)
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

# Reasons the node rejects an input for, in the order they are checked (the one
# vocabulary and the checks live in softarm_model.model.inputs).
REJECT_REASONS = SAMPLE_REASONS + ('stamp_backwards',)

BACKBONE_COLOR = (0.15, 0.55, 0.95, 1.0)
TENDON_COLORS = ((0.95, 0.3, 0.2, 1.0), (0.2, 0.8, 0.3, 1.0),   # tendon_1 (+y), tendon_2
                 (0.95, 0.75, 0.1, 1.0), (0.65, 0.35, 0.9, 1.0),  # more tendons (3-D), cycled
                 (0.1, 0.8, 0.85, 1.0), (0.9, 0.4, 0.7, 1.0))


# --- stamps -------------------------------------------------------------------------------

def stamp_to_ns(stamp):
    """Return integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def stamp_from_ns(nanoseconds):
    """Return a ``builtin_interfaces/Time`` for integer nanoseconds."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _time(stamp):
    return stamp if isinstance(stamp, Time) else stamp_from_ns(stamp)


def header(stamp, frame_id):
    """Return a ``std_msgs/Header`` (stamp: Time or integer nanoseconds)."""
    return Header(stamp=_time(stamp), frame_id=frame_id)


# --- inbound ------------------------------------------------------------------------------

def check_tensions(values, negative_tolerance=NEGATIVE_TOLERANCE_N):
    """
    Return ``values`` as a float array after the finite / non-negative checks.

    Values in ``[-negative_tolerance, 0)`` (load-cell noise around zero) become 0; anything
    more negative is rejected, as is NaN or inf. Raises RejectedInput.
    """
    row = np.array([[float(v) for v in values]])
    reason = value_reasons(row, negative_tolerance)[0]
    if reason:
        raise RejectedInput(reason, f'tensions {row[0].tolist()} N: {REASONS[reason]}')
    return clip_noise(row[0])


def tensions_from_joint_state(msg, tendon_names, negative_tolerance=NEGATIVE_TOLERANCE_N,
                              reference_ns=None, future_tolerance=FUTURE_TOLERANCE_S):
    """
    Return the tensions of a JointState ordered as ``tendon_names`` [N].

    ``msg`` is a ``sensor_msgs/JointState`` whose ``effort`` holds tensions; names are
    matched, the order in the message does not matter. The verdict, stamp included, is
    ``inputs.check_tension_sample``'s, the same as the bag reader's. Raises RejectedInput.
    """
    stamp = msg.header.stamp
    return check_tension_sample(
        msg.name, msg.effort, tendon_names, negative_tolerance,
        stamp=(stamp.sec, stamp.nanosec), other_lengths=(len(msg.position), len(msg.velocity)),
        reference_ns=reference_ns, future_tolerance=future_tolerance)[0]


# --- outbound -----------------------------------------------------------------------------

def quaternion_about_z(phi):
    """Return the ``geometry_msgs/Quaternion`` of a rotation by ``phi`` [rad] about z."""
    half = 0.5 * float(phi)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def pose(x, y, phi):
    """Return the ``geometry_msgs/Pose`` at (x, y, 0) rotated by ``phi`` about z."""
    return Pose(position=Point(x=float(x), y=float(y), z=0.0),
                orientation=quaternion_about_z(phi))


def resample(X, x, y, phi, points=0):
    """
    Return (x, y, phi) at ``points`` nodes evenly spaced in arc length (0: unchanged).

    ``X`` is the undeformed arc length of the solver nodes; values between nodes are
    interpolated linearly.
    """
    X, x, y, phi = (np.asarray(a, dtype=float) for a in (X, x, y, phi))
    if not points or points == X.size:
        return x, y, phi
    if points < 2:
        raise ValueError(f'points must be 0 or >= 2, got {points}')
    grid = np.linspace(X[0], X[-1], int(points))
    return np.interp(grid, X, x), np.interp(grid, X, y), np.interp(grid, X, phi)


def path_message(x, y, phi, stamp, frame_id):
    """Return a ``nav_msgs/Path`` through (x, y) base to tip, oriented by phi about z."""
    head = header(stamp, frame_id)
    half = 0.5 * np.asarray(phi, dtype=float)
    rows = zip(np.asarray(x, dtype=float).tolist(), np.asarray(y, dtype=float).tolist(),
               np.sin(half).tolist(), np.cos(half).tolist())
    poses = []
    for px, py, qz, qw in rows:
        stamped = PoseStamped()
        stamped.header = head
        position = stamped.pose.position
        position.x = px
        position.y = py
        orientation = stamped.pose.orientation
        orientation.z = qz
        orientation.w = qw
        poses.append(stamped)
    return Path(header=head, poses=poses)


def pose_stamped_message(x, y, phi, stamp, frame_id):
    """Return a ``geometry_msgs/PoseStamped`` at (x, y) oriented by phi about z."""
    return PoseStamped(header=header(stamp, frame_id), pose=pose(x, y, phi))


def tendon_paths(x, y, phi, tendon_offset):
    """
    Return the tendon polylines ((x1, y1), (x2, y2)) at +/- Rc along the section normal.

    Tendon 1 runs on the +y side (normal (-sin phi, cos phi)), tendon 2 on the other.
    """
    x, y, phi = (np.asarray(a, dtype=float) for a in (x, y, phi))
    nx, ny = -np.sin(phi), np.cos(phi)
    return ((x + tendon_offset * nx, y + tendon_offset * ny),
            (x - tendon_offset * nx, y - tendon_offset * ny))


def _line_strip(head, ns, marker_id, x, y, width, color, z=None):
    r, g, b, a = (float(c) for c in np.float32(color))   # as float32 on the wire
    marker = Marker(header=head, ns=ns, id=marker_id, type=Marker.LINE_STRIP,
                    action=Marker.ADD, color=ColorRGBA(r=r, g=g, b=b, a=a))
    marker.pose.orientation.w = 1.0
    marker.scale.x = float(width)
    xs, ys = np.asarray(x, dtype=float).tolist(), np.asarray(y, dtype=float).tolist()
    if z is None:
        marker.points = [Point(x=px, y=py, z=0.0) for px, py in zip(xs, ys)]
    else:
        zs = np.asarray(z, dtype=float).tolist()
        marker.points = [Point(x=px, y=py, z=pz) for px, py, pz in zip(xs, ys, zs)]
    return marker


def markers_message(x, y, phi, tendon_offset, stamp, frame_id, line_width=0.004):
    """
    Return a ``visualization_msgs/MarkerArray``: the backbone and both tendon paths.

    Markers: ns ``backbone`` id 0 (a line strip of width 2 * ``line_width``), ns
    ``tendons`` ids 1 and 2 (tendon_1 and tendon_2, at +/- ``tendon_offset`` along the
    cross-section normal). Ids are stable, so each message replaces the previous shape.
    """
    head = header(stamp, frame_id)
    (x1, y1), (x2, y2) = tendon_paths(x, y, phi, tendon_offset)
    return MarkerArray(markers=[
        _line_strip(head, 'backbone', 0, x, y, 2.0 * line_width, BACKBONE_COLOR),
        _line_strip(head, 'tendons', 1, x1, y1, line_width, TENDON_COLORS[0]),
        _line_strip(head, 'tendons', 2, x2, y2, line_width, TENDON_COLORS[1]),
    ])


# --- serialized (CDR) twins ---------------------------------------------------------------

PATH = 'nav_msgs/msg/Path'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'


@functools.lru_cache(maxsize=64)
def _plan(msgtype, frame_id, poses=None, lines=None):
    """
    Return the codec's ``Plan`` of one output structure (cached: it follows the settings).

    ``poses``: the pose count of a Path; ``lines``: (ns, id, width, rgba, points) per marker.
    """
    head = {'frame_id': frame_id}
    if msgtype == PATH:
        template = {'header': head, 'poses': [{'header': head}] * poses}
    elif msgtype == POSE_STAMPED:
        template = {'header': head}
    else:
        template = {'markers': [
            {'header': head, 'ns': ns, 'id': marker_id, 'type': Marker.LINE_STRIP,
             'action': Marker.ADD, 'pose': {'orientation': {'w': 1.0}},
             'scale': {'x': width}, 'color': dict(zip('rgba', color)), 'points': [{}] * n}
            for ns, marker_id, width, color, n in lines]}
    return cdr.Plan(msgtype, template)


def _stamp_columns(prefix, stamp):
    sec, nanosec = divmod(stamp_to_ns(stamp) if isinstance(stamp, Time) else int(stamp),
                          1_000_000_000)
    return {prefix + 'sec': sec, prefix + 'nanosec': nanosec}


def _pose_rows(x, y, phi):
    """Return (n, 7) rows (x, y, z, qx, qy, qz, qw) of planar poses rotated about z."""
    half = 0.5 * np.asarray(phi, dtype=float)
    rows = np.zeros((half.size, 7))
    rows[:, 0] = np.asarray(x, dtype=float).ravel()
    rows[:, 1] = np.asarray(y, dtype=float).ravel()
    rows[:, 5] = np.sin(half).ravel()
    rows[:, 6] = np.cos(half).ravel()
    return rows


def _pose_row_cdr(row, stamp, frame_id):
    """Serialize a ``geometry_msgs/PoseStamped`` of one pose row (x, y, z, qx, qy, qz, qw)."""
    return _plan(POSE_STAMPED, frame_id).encode(
        {**_stamp_columns('header.stamp.', stamp), 'pose': row})


def pose_stamped_cdr(x, y, phi, stamp, frame_id):
    """Return the serialized ``geometry_msgs/PoseStamped`` of ``pose_stamped_message``."""
    return _pose_row_cdr(_pose_rows(x, y, phi), stamp, frame_id)


def path_cdr(x, y, phi, stamp, frame_id):
    """Return the serialized ``nav_msgs/Path`` of ``path_message``."""
    return _path_rows_cdr(_pose_rows(x, y, phi), stamp, frame_id)


def _path_rows_cdr(rows, stamp, frame_id):
    """Serialize a ``nav_msgs/Path`` of pose rows (n, 7): x, y, z, qx, qy, qz, qw."""
    columns = {**_stamp_columns('header.stamp.', stamp), 'poses.pose': rows}
    if rows.shape[0]:
        columns.update(_stamp_columns('poses.header.stamp.', stamp))
    return _plan(PATH, frame_id, poses=rows.shape[0]).encode(columns)


def _markers_cdr(lines, stamp, frame_id):
    """Serialize a MarkerArray of line strips: (ns, id, xyz (n, 3), width, rgba) each."""
    key = tuple((ns, marker_id, float(width), tuple(float(c) for c in color), len(xyz))
                for ns, marker_id, xyz, width, color in lines)
    columns = {'markers.points': np.concatenate([np.zeros((0, 3))] +
                                                [line[2] for line in lines])}
    if lines:
        columns.update(_stamp_columns('markers.header.stamp.', stamp))
    return _plan(MARKER_ARRAY, frame_id, lines=key).encode(columns)


def _xyz(x, y, z=None):
    points = np.zeros((np.size(x), 3))
    points[:, 0] = np.asarray(x, dtype=float).ravel()
    points[:, 1] = np.asarray(y, dtype=float).ravel()
    if z is not None:
        points[:, 2] = np.asarray(z, dtype=float).ravel()
    return points


def markers_cdr(x, y, phi, tendon_offset, stamp, frame_id, line_width=0.004):
    """Return the serialized ``visualization_msgs/MarkerArray`` of ``markers_message``."""
    (x1, y1), (x2, y2) = tendon_paths(x, y, phi, tendon_offset)
    return _markers_cdr([
        ('backbone', 0, _xyz(x, y), 2.0 * line_width, BACKBONE_COLOR),
        ('tendons', 1, _xyz(x1, y1), line_width, TENDON_COLORS[0]),
        ('tendons', 2, _xyz(x2, y2), line_width, TENDON_COLORS[1])], stamp, frame_id)


# --- from a SolveResult (single solve) ----------------------------------------------------

def curve_points(result, points=0):
    """
    Return (x, y, phi) of a single-sample SolveResult at ``points`` nodes (0: solver nodes).

    Resampled positions come from ``SolveResult.points_at`` (cubic Hermite with the exact
    tangents, as accurate as the integrator); phi is interpolated linearly.
    """
    if not points or points == result.X.size:
        return result.x, result.y, result.phi
    if points < 2:
        raise ValueError(f'points must be 0 or >= 2, got {points}')
    grid = np.linspace(result.X[0], result.X[-1], int(points))
    xy = result.points_at(grid)
    return xy[:, 0], xy[:, 1], np.interp(grid, result.X, result.phi)


def path_from_result(result, stamp, frame_id, points=0, serialized=False):
    """
    Return the ``nav_msgs/Path`` of a single-sample SolveResult (planar or 3-D).

    ``points`` resamples the curve (0: one pose per solver node); ``serialized`` returns
    the CDR bytes instead of the message.
    """
    if result.spatial:
        rows = pose_rows3(*frames_at(result, _even_grid(result, points)))
        return _path_rows_cdr(rows, stamp, frame_id) if serialized else \
            _path_rows_message(rows, stamp, frame_id)
    build = path_cdr if serialized else path_message
    return build(*curve_points(result, points), stamp, frame_id)


def tip_row(result):
    """Return the tip pose row (x, y, z, qx, qy, qz, qw) of a single-sample SolveResult."""
    if result.spatial:
        return pose_rows3(*frames_at(result))[-1]
    return _pose_rows(result.x[-1], result.y[-1], result.phi[-1])[0]


def marker_rows(result, markers):
    """Return pose rows (k, 7) of a 3-D result's marker points: position, section frame."""
    _, quaternions = frames_at(result, np.array([m.s for m in markers], dtype=float))
    return pose_rows3(result.markers, quaternions)


def tip_pose_from_result(result, stamp, frame_id, serialized=False):
    """Return the tip ``geometry_msgs/PoseStamped`` of a single-sample SolveResult."""
    row = tip_row(result)
    if serialized:
        return _pose_row_cdr(row, stamp, frame_id)
    return _pose_row_message(row, header(stamp, frame_id))


def markers_from_result(result, tendon_offset, stamp, frame_id, points=0, line_width=0.004,
                        serialized=False, tendons=None):
    """
    Return the ``visualization_msgs/MarkerArray`` of a single-sample SolveResult.

    Planar results use ``tendon_offset``; 3-D results need ``tendons`` (the params'
    ``arm_tendons``) and give one path per tendon (``spatial_markers``).
    """
    if result.spatial:
        if tendons is None:
            raise ValueError('a 3-D result needs the tendons (params.arm_tendons)')
        return spatial_markers(result, tendons, stamp, frame_id, points, line_width,
                               serialized)
    build = markers_cdr if serialized else markers_message
    return build(*curve_points(result, points), tendon_offset, stamp, frame_id, line_width)


# --- 3-D (a spatial SolveResult) ----------------------------------------------------------

def _even_grid(result, points):
    """Return ``points`` arc lengths evenly spaced over the arm (None: the solver nodes)."""
    if not points:
        return None
    if points < 2:
        raise ValueError(f'points must be 0 or >= 2, got {points}')
    grid = np.linspace(result.X[0], result.X[-1], int(points))
    return None if np.array_equal(grid, result.X) else grid


def frames_at(result, arc=None):
    """
    Return centroids (n, 3) and section quaternions (n, 4; w, x, y, z) of a 3-D result.

    ``arc``: undeformed arc lengths (None: the solver nodes, exact). Positions between
    nodes come from ``SolveResult.points_at``; quaternions are interpolated linearly
    between neighbouring nodes and normalised.
    """
    if arc is None:
        return np.stack([result.x, result.y, result.z], axis=-1), result.quaternion
    arc = np.asarray(arc, dtype=float)
    X, quat = result.X, result.quaternion
    i = np.clip(np.searchsorted(X, arc, side='right') - 1, 0, X.size - 2)
    u = ((arc - X[i]) / (X[i + 1] - X[i]))[:, None]
    q0, q1 = quat[i], quat[i + 1]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0.0, -q1, q1)
    q = (1.0 - u) * q0 + u * q1
    return result.points_at(arc), q / np.linalg.norm(q, axis=1, keepdims=True)


def rotation_from_quaternion(q):
    """Return rotation matrices (n, 3, 3) of unit quaternions (n, 4; w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def pose_rows3(positions, quaternions):
    """Return (n, 7) rows (x, y, z, qx, qy, qz, qw) of 3-D poses (quaternions w first)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    quaternions = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    return np.concatenate([positions, quaternions[:, 1:], quaternions[:, :1]], axis=1)


def _pose_row_message(row, head):
    stamped = PoseStamped()
    stamped.header = head
    position, orientation = stamped.pose.position, stamped.pose.orientation
    position.x, position.y, position.z, orientation.x, orientation.y, orientation.z, \
        orientation.w = (float(v) for v in row)
    return stamped


def _path_rows_message(rows, stamp, frame_id):
    head = header(stamp, frame_id)
    return Path(header=head, poses=[_pose_row_message(row, head) for row in rows.tolist()])


def tendon_path3(result, tendon, points=0):
    """
    Return the path (n, 3) of one tendon of a 3-D result, base to anchor.

    A tendon at angle theta and offset d(s) runs at r + d (cos theta e_y + sin theta e_z),
    e_y and e_z the section axes (docs/model3d.md); ``points`` as for ``shape``.
    """
    X = result.X
    grid = _even_grid(result, points)
    end = tendon.anchor * (1 + 1e-12)
    if grid is None:
        arc = X[X <= end]
        positions, rotation = frames_at(result)[0][:arc.size], result.rotation[:arc.size]
    else:
        arc = grid[grid < tendon.anchor * (1 - 1e-12)]
        arc = np.append(arc, min(tendon.anchor, X[-1]))
        positions, quat = frames_at(result, arc)
        rotation = rotation_from_quaternion(quat)
    c, s = tendon.direction
    offset = tendon.offset_at(arc)[:, None]
    return positions + offset * (c * rotation[:, :, 1] + s * rotation[:, :, 2])


def spatial_markers(result, tendons, stamp, frame_id, points=0, line_width=0.004,
                    serialized=False):
    """
    Return the MarkerArray of a 3-D result: the backbone and one path per tendon.

    Markers: ns ``backbone`` id 0 (width 2 * ``line_width``), ns ``tendons`` ids 1 ... N in
    the params' tendon order, each from the base to its anchor. ``serialized``: CDR bytes.
    """
    grid = _even_grid(result, points)
    centre = frames_at(result, grid)[0]
    lines = [('backbone', 0, centre, 2.0 * line_width, BACKBONE_COLOR)]
    for k, tendon in enumerate(tendons):
        lines.append(('tendons', k + 1, tendon_path3(result, tendon, points), line_width,
                      TENDON_COLORS[k % len(TENDON_COLORS)]))
    if serialized:
        return _markers_cdr(lines, stamp, frame_id)
    head = header(stamp, frame_id)
    return MarkerArray(markers=[
        _line_strip(head, ns, marker_id, xyz[:, 0], xyz[:, 1], width, color, xyz[:, 2])
        for ns, marker_id, xyz, width, color in lines])


# --- back to arrays (tests, bag tools) ----------------------------------------------------

def yaw_from_quaternion(q):
    """Return the rotation angle about z of a planar ``geometry_msgs/Quaternion``."""
    return 2.0 * math.atan2(q.z, q.w)


def path_to_arrays(path):
    """Return (x, y, phi) arrays of a ``nav_msgs/Path``."""
    rows = [(p.pose.position.x, p.pose.position.y, yaw_from_quaternion(p.pose.orientation))
            for p in path.poses]
    return tuple(np.array(col, dtype=float) for col in zip(*rows)) if rows else \
        (np.empty(0), np.empty(0), np.empty(0))


def pose_to_arrays(pose):
    """Return the position (3,) and quaternion (4,; w, x, y, z) of a ``geometry_msgs/Pose``."""
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([q.w, q.x, q.y, q.z])


def path_to_poses(path):
    """Return positions (n, 3) and quaternions (n, 4; w, x, y, z) of a ``nav_msgs/Path``."""
    pairs = [pose_to_arrays(p.pose) for p in path.poses]
    if not pairs:
        return np.empty((0, 3)), np.empty((0, 4))
    return np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
