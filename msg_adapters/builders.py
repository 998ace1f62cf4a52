"""Builders for the output messages: PoseArray, PolygonStamped, MarkerArray, CameraInfo.

Every builder copies the header it is given and never keeps references to
the caller's arrays.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import (
    Point,
    Point32,
    Polygon,
    PolygonStamped,
    Pose,
    PoseArray,
    Quaternion,
    Vector3,
)
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from clothgrasp_ros.types import CameraIntrinsics

from ._util import copy_header

__all__ = [
    "make_pose_array",
    "grasp_orientations",
    "make_polygon_stamped",
    "make_marker_array",
    "sphere_marker",
    "arrow_marker",
    "line_strip_marker",
    "text_marker",
    "make_camera_info",
]


def _points(name, value, width=3):
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 1 and a.size == width:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {np.shape(value)}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def grasp_orientations(normals) -> np.ndarray:
    """Quaternions (x, y, z, w) whose z axis points along ``-normal``.

    Parameters
    ----------
    normals : (N, 3) array
        Surface normals pointing toward the camera (any length > 0).

    Returns
    -------
    (N, 4) float64 ndarray
        Unit quaternions (ROS order x, y, z, w).  The frame's z axis is
        ``-n / |n|`` (into the cloth, the approach direction of a gripper);
        its x axis is the camera x axis made orthogonal to z (the camera y
        axis when z is nearly parallel to camera x); y = z cross x.
    """
    n = _points("normals", normals)
    length = np.linalg.norm(n, axis=1)
    if (length < 1e-12).any():
        raise ValueError("normals must be non-zero")
    z = -n / length[:, None]
    ref = np.tile([1.0, 0.0, 0.0], (len(z), 1))
    parallel = np.abs(z[:, 0]) > 0.9
    ref[parallel] = [0.0, 1.0, 0.0]
    x = ref - (ref * z).sum(1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    rot = np.stack([x, y, z], axis=2)  # columns are the frame axes
    # scipy.spatial takes ~0.25 s to import: only the pose arrays need it
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rot).as_quat()


def make_pose_array(header, positions, normals) -> PoseArray:
    """Grasp poses: one pose per point, z axis into the cloth.

    Parameters
    ----------
    header : std_msgs.msg.Header
        Copied (use the input cloud's header: same stamp and frame).
    positions : (N, 3) array
        Points in metres, in ``header.frame_id``.
    normals : (N, 3) array
        Surface normals there, pointing toward the camera.  The pose's z axis
        is ``-normal`` (the approach direction into the cloth); see
        :func:`grasp_orientations` for the other axes.

    Returns
    -------
    geometry_msgs.msg.PoseArray
    """
    p = _points("positions", positions)
    q = grasp_orientations(normals) if len(p) else np.zeros((0, 4))
    if len(q) != len(p):
        raise ValueError(f"normals has {len(q)} rows but positions has {len(p)}")
    msg = PoseArray()
    msg.header = copy_header(header)
    msg.poses = [
        Pose(
            position=Point(x=float(a[0]), y=float(a[1]), z=float(a[2])),
            orientation=Quaternion(x=float(b[0]), y=float(b[1]), z=float(b[2]), w=float(b[3])),
        )
        for a, b in zip(p, q)
    ]
    return msg


def make_polygon_stamped(header, points) -> PolygonStamped:
    """A polygon (e.g. the key-part contour) in metres.

    Parameters
    ----------
    header : std_msgs.msg.Header
    points : (N, 3) array
        Vertices in metres, in order (N may be 0).
    """
    p = np.zeros((0, 3)) if np.size(points) == 0 else _points("points", points)
    msg = PolygonStamped()
    msg.header = copy_header(header)
    msg.polygon = Polygon(points=[Point32(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in p])
    return msg


def _colour(color):
    c = np.asarray(color, dtype=np.float64).ravel()
    if c.size == 3:
        c = np.append(c, 1.0)
    if c.size != 4 or not np.all((c >= 0) & (c <= 1)):
        raise ValueError(f"color must be (r, g, b[, a]) in [0, 1], got {color!r}")
    return ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))


def _marker(header, ns, marker_id, kind, color, lifetime_s):
    m = Marker()
    m.header = copy_header(header)
    m.ns = str(ns)
    m.id = int(marker_id)
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color = _colour(color)
    sec = int(lifetime_s)
    m.lifetime = Duration(sec=sec, nanosec=int(round((lifetime_s - sec) * 1e9)))
    return m


def sphere_marker(
    header, ns, marker_id, position, diameter=0.02, color=(1, 0, 0, 1), lifetime_s=0.0
) -> Marker:
    """A sphere of ``diameter`` metres at ``position`` (3,)."""
    m = _marker(header, ns, marker_id, Marker.SPHERE, color, lifetime_s)
    p = _points("position", position)[0]
    m.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
    m.scale = Vector3(x=float(diameter), y=float(diameter), z=float(diameter))
    return m


def arrow_marker(
    header, ns, marker_id, start, end, shaft_diameter=0.005, color=(0, 1, 0, 1), lifetime_s=0.0
) -> Marker:
    """An arrow from ``start`` to ``end`` (both (3,), metres)."""
    m = _marker(header, ns, marker_id, Marker.ARROW, color, lifetime_s)
    a, b = _points("start", start)[0], _points("end", end)[0]
    m.points = [
        Point(x=float(a[0]), y=float(a[1]), z=float(a[2])),
        Point(x=float(b[0]), y=float(b[1]), z=float(b[2])),
    ]
    d = float(shaft_diameter)
    m.scale = Vector3(x=d, y=2 * d, z=3 * d)  # shaft diameter, head diameter, head length
    return m


def line_strip_marker(
    header, ns, marker_id, points, width=0.004, color=(0, 0, 1, 1), closed=False, lifetime_s=0.0
) -> Marker:
    """A line strip through ``points`` (N, 3); ``closed`` repeats the first point at the end."""
    m = _marker(header, ns, marker_id, Marker.LINE_STRIP, color, lifetime_s)
    p = np.zeros((0, 3)) if np.size(points) == 0 else _points("points", points)
    if closed and len(p):
        p = np.vstack([p, p[:1]])
    m.points = [Point(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in p]
    m.scale = Vector3(x=float(width), y=0.0, z=0.0)
    return m


def text_marker(
    header, ns, marker_id, position, text, height=0.03, color=(1, 1, 1, 1), lifetime_s=0.0
) -> Marker:
    """View-facing ``text`` of ``height`` metres at ``position`` (3,)."""
    m = _marker(header, ns, marker_id, Marker.TEXT_VIEW_FACING, color, lifetime_s)
    p = _points("position", position)[0]
    m.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
    m.scale = Vector3(x=0.0, y=0.0, z=float(height))
    m.text = str(text)
    return m


def make_marker_array(markers, header=None, delete_all=True) -> MarkerArray:
    """A MarkerArray, by default starting with a DELETEALL so each frame replaces the last.

    Parameters
    ----------
    markers : iterable of visualization_msgs.msg.Marker
        E.g. from :func:`sphere_marker`, :func:`arrow_marker`,
        :func:`line_strip_marker`, :func:`text_marker` (used as given).
    header : std_msgs.msg.Header, optional
        Header of the DELETEALL marker; default the first marker's.
    delete_all : bool
        Put a ``Marker.DELETEALL`` first.
    """
    markers = list(markers)
    for i, m in enumerate(markers):
        if not isinstance(m, Marker):
            raise TypeError(
                f"markers[{i}] must be a visualization_msgs.msg.Marker, got {type(m).__name__}"
            )
    out = MarkerArray()
    if delete_all:
        d = Marker()
        d.header = copy_header(
            header if header is not None else (markers[0].header if markers else None)
        )
        d.action = Marker.DELETEALL
        out.markers.append(d)
    out.markers.extend(markers)
    return out


def make_camera_info(header, intrinsics: CameraIntrinsics) -> CameraInfo:
    """CameraInfo of a distortion-free pinhole camera.

    Parameters
    ----------
    header : std_msgs.msg.Header
    intrinsics : CameraIntrinsics

    Returns
    -------
    sensor_msgs.msg.CameraInfo
        ``k`` = [fx 0 cx; 0 fy cy; 0 0 1], ``p`` = [K | 0], ``r`` = identity,
        ``distortion_model`` "plumb_bob" with empty ``d`` (no distortion),
        width and height of the intrinsics.
    """
    if not isinstance(intrinsics, CameraIntrinsics):
        raise TypeError(f"intrinsics must be a CameraIntrinsics, got {type(intrinsics).__name__}")
    msg = CameraInfo()
    msg.header = copy_header(header)
    msg.width, msg.height = int(intrinsics.width), int(intrinsics.height)
    msg.distortion_model = "plumb_bob"
    msg.d = []
    k = intrinsics.K
    msg.k = [float(v) for v in k.ravel()]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [float(v) for v in np.hstack([k, np.zeros((3, 1))]).ravel()]
    return msg
