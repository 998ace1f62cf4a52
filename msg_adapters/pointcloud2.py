"""``sensor_msgs/PointCloud2`` <-> :class:`~clothgrasp_ros.types.OrganizedCloud` and plain arrays.

Reading accepts any field order and offsets, padding inside ``point_step``
and at the end of each row (``row_step > width * point_step``), big-endian
data (converted to native order), organized (``height > 1``) and unorganized
clouds.  Every result is a copy: the message is never referenced or changed.

Writing follows PCL's convention (what ``pcl_conversions`` and RViz expect):
fields ``x y z`` FLOAT32 at offsets 0, 4, 8 and ``rgb`` FLOAT32 at offset 12
holding the packed bits ``0x00RRGGBB``; little-endian; ``is_dense`` False when
a point is NaN.
"""

from __future__ import annotations

import cv2
import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from clothgrasp_ros.types import OrganizedCloud

from ._util import copy_header, row_buffer, to_byte_array

__all__ = ["from_pointcloud2", "to_pointcloud2", "make_pointcloud2", "read_fields", "field_names"]

#: PointField datatype -> numpy type character + size.
_DATATYPES = {
    PointField.INT8: "i1",
    PointField.UINT8: "u1",
    PointField.INT16: "i2",
    PointField.UINT16: "u2",
    PointField.INT32: "i4",
    PointField.UINT32: "u4",
    PointField.FLOAT32: "f4",
    PointField.FLOAT64: "f8",
}
_NUMPY_TO_DATATYPE = {np.dtype(v).str[1:]: k for k, v in _DATATYPES.items()}


def _layout(msg):
    """Validate the message's geometry; return (fields dict, byte buffer, byte order char)."""
    if not isinstance(msg, PointCloud2):
        raise TypeError(f"msg must be a sensor_msgs.msg.PointCloud2, got {type(msg).__name__}")
    h, w, ps = int(msg.height), int(msg.width), int(msg.point_step)
    if h == 0 or w == 0:
        raise ValueError(f"PointCloud2 is empty: height={h}, width={w}")
    if ps == 0:
        raise ValueError("PointCloud2.point_step must be > 0")
    buf = row_buffer(msg, "PointCloud2", "row_step", "point_step", ps)
    order = ">" if msg.is_bigendian else "<"
    fields = {}
    for f in msg.fields:
        if f.datatype not in _DATATYPES:
            raise ValueError(f"PointCloud2 field {f.name!r} has unsupported datatype {f.datatype}")
        count = max(int(f.count), 1)
        size = np.dtype(_DATATYPES[f.datatype]).itemsize
        if int(f.offset) + size * count > ps:
            raise ValueError(
                f"PointCloud2 field {f.name!r} (offset {f.offset}, {count} x {size} bytes) "
                f"does not fit in point_step {ps}"
            )
        if f.name in fields:
            raise ValueError(f"PointCloud2 field {f.name!r} appears twice")
        fields[f.name] = (int(f.offset), _DATATYPES[f.datatype], count)
    return fields, buf, order


def _strided(buf, msg, offset, dtype, channels=None):
    """(H, W[, channels]) strided view of one field (or consecutive same-type fields) of the buffer."""
    h, w = int(msg.height), int(msg.width)
    dt = np.dtype(dtype)
    if channels is None:
        return np.ndarray(
            (h, w), dt, buffer=buf, offset=offset, strides=(int(msg.row_step), int(msg.point_step))
        )
    return np.ndarray(
        (h, w, channels),
        dt,
        buffer=buf,
        offset=offset,
        strides=(int(msg.row_step), int(msg.point_step), dt.itemsize),
    )


def field_names(msg) -> list:
    """Names of the message's fields, in message order."""
    return [f.name for f in msg.fields]


def from_pointcloud2(msg) -> OrganizedCloud:
    """Convert a PointCloud2 into an :class:`OrganizedCloud` (a copy).

    Parameters
    ----------
    msg : sensor_msgs.msg.PointCloud2
        Needs fields ``x``, ``y``, ``z`` (any numeric type, count 1); colour
        from ``rgb`` (FLOAT32 packed bits or UINT32) or ``rgba`` (UINT32
        ``0xAARRGGBB``) when present.  Other fields are ignored.

    Returns
    -------
    OrganizedCloud
        ``xyz`` (height, width, 3) float32 metres, ``rgb`` (height, width, 3)
        uint8 or None.  An unorganized message (height 1) gives (1, N, 3).
        Values beyond the float32 range (a FLOAT64 field) become +-inf, i.e.
        invalid points, without a warning.

    Raises
    ------
    ValueError
        Naming the offending field: data length != height * row_step,
        row_step < width * point_step, missing x/y/z, unsupported datatype,
        a field not fitting in point_step.
    TypeError
        When ``msg`` is not a PointCloud2.
    """
    fields, buf, order = _layout(msg)
    for name in ("x", "y", "z"):
        if name not in fields:
            raise ValueError(
                f"PointCloud2 has no field {name!r} (fields: {' '.join(fields) or 'none'})"
            )
        if fields[name][2] != 1:
            raise ValueError(f"PointCloud2 field {name!r} has count {fields[name][2]}, expected 1")
    h, w = int(msg.height), int(msg.width)
    (ox, tx, _), (oy, ty, _), (oz, tz, _) = fields["x"], fields["y"], fields["z"]
    if tx == ty == tz == "f4" and oy == ox + 4 and oz == ox + 8:
        # The usual layout: the 12 bytes of x y z of a point copied as one void element,
        # not three floats.
        xyz = _strided(buf, msg, ox, "V12").copy().view(order + "f4").reshape(h, w, 3)
        if order == ">":
            xyz = xyz.astype(np.float32)
    else:
        xyz = np.empty((h, w, 3), dtype=np.float32)
        # FLOAT64 beyond the float32 range becomes +-inf (an invalid point), silently.
        with np.errstate(over="ignore", invalid="ignore"):
            for k, (o, t, _) in enumerate((fields["x"], fields["y"], fields["z"])):
                xyz[:, :, k] = _strided(buf, msg, o, order + t)
    rgb = None
    name = "rgb" if "rgb" in fields else ("rgba" if "rgba" in fields else None)
    if name is not None:
        o, t, c = fields[name]
        if t not in ("f4", "u4", "i4") or c != 1:
            raise ValueError(
                f"PointCloud2 field {name!r} must be one FLOAT32 or UINT32, got {t} x {c}"
            )
        # Packed 0x??RRGGBB: in memory b g r a (little-endian) or a r g b (big-endian).
        quad = _strided(buf, msg, o, "V4").copy().view(np.uint8).reshape(h, w, 4)
        if order == "<":
            rgb = cv2.cvtColor(
                quad, cv2.COLOR_BGRA2RGB
            )  # one pass over the pixels, not a strided numpy copy
        else:
            rgb = np.ascontiguousarray(quad[:, :, 1:])
    return OrganizedCloud(xyz=xyz, rgb=rgb)


def to_pointcloud2(cloud: OrganizedCloud, header) -> PointCloud2:
    """Convert an :class:`OrganizedCloud` into a PointCloud2 (PCL layout).

    Parameters
    ----------
    cloud : OrganizedCloud
        (H, W) cloud; organized in the message (height H) when ``H > 1``.
    header : std_msgs.msg.Header
        Copied into the message (stamp and frame_id).

    Returns
    -------
    sensor_msgs.msg.PointCloud2
        Fields ``x y z rgb`` (FLOAT32, offsets 0 4 8 12, point_step 16) or
        ``x y z`` (point_step 12) when ``cloud.rgb`` is None; little-endian;
        ``is_dense`` is False when any point is NaN.
    """
    if not isinstance(cloud, OrganizedCloud):
        raise TypeError(f"cloud must be an OrganizedCloud, got {type(cloud).__name__}")
    h, w = cloud.shape
    n = h * w
    has_rgb = cloud.rgb is not None
    step = 16 if has_rgb else 12
    rec = np.empty(n, dtype=[("xyz", "V12"), ("rgb", "<u4")] if has_rgb else [("xyz", "V12")])
    # One 12-byte void copy per point, not three strided float copies.
    rec["xyz"] = cloud.xyz.astype("<f4", copy=False).reshape(n, 3).view("V12").reshape(n)
    if has_rgb:
        # rgb -> b g r a bytes = little-endian 0x00RRGGBB (PCL's packed rgb), in one cv2 pass
        bgra = cv2.cvtColor(cloud.rgb, cv2.COLOR_RGB2BGRA).reshape(n, 4)
        bgra[:, 3] = 0
        rec["rgb"] = bgra.view("<u4").reshape(n)
    msg = PointCloud2()
    msg.header = copy_header(header)
    msg.height, msg.width = h, w
    names = ("x", "y", "z", "rgb") if has_rgb else ("x", "y", "z")
    msg.fields = [
        PointField(name=nm, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, nm in enumerate(names)
    ]
    msg.is_bigendian = False
    msg.point_step = step
    msg.row_step = step * w
    msg.data = to_byte_array(rec)
    msg.is_dense = bool(cloud.valid.all())
    return msg


def make_pointcloud2(header, fields: dict, is_dense=None) -> PointCloud2:
    """Build a PointCloud2 from named arrays (one field per array).

    Parameters
    ----------
    header : std_msgs.msg.Header
        Copied into the message.
    fields : dict of str -> ndarray
        Field name -> (H, W) (organized) or (N,) (unorganized, height 1)
        array, all of the same shape, in the order the fields should appear.
        The datatype follows the array's dtype (float32 -> FLOAT32, float64
        -> FLOAT64, int/uint 8-32 bits -> the PointField type); bool is
        stored as UINT8.  E.g. the wrinkle candidates
        ``{"u": .., "v": .., "x": .., ..., "score": ..}`` as float32.
    is_dense : bool, optional
        Default: True when no float field holds a NaN or inf.

    Returns
    -------
    sensor_msgs.msg.PointCloud2
        Little-endian, fields packed without padding.  N = 0 gives an empty
        cloud (height 1, width 0).
    """
    if not isinstance(fields, dict) or not fields:
        raise ValueError("fields must be a non-empty dict of name -> array")
    arrays = {}
    shape = None
    for name, value in fields.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"fields: field names must be non-empty strings, got {name!r}")
        a = np.asarray(value)
        if a.dtype == bool:
            a = a.astype(np.uint8)
        key = a.dtype.str[1:] if a.dtype.kind in "fiu" else None
        if key not in _NUMPY_TO_DATATYPE:
            raise ValueError(
                f"fields[{name!r}]: unsupported dtype {a.dtype} (use float32/64 or int/uint 8-32)"
            )
        if a.ndim not in (1, 2):
            raise ValueError(f"fields[{name!r}] must be (N,) or (H, W), got shape {a.shape}")
        if shape is None:
            shape = a.shape
        elif a.shape != shape:
            raise ValueError(
                f"fields[{name!r}] has shape {a.shape}, expected {shape} like the first field"
            )
        arrays[name] = a
    h, w = (1, shape[0]) if len(shape) == 1 else shape
    dtype = np.dtype([(name, "<" + a.dtype.str[1:]) for name, a in arrays.items()])
    rec = np.empty(h * w, dtype=dtype)
    dense = True
    for name, a in arrays.items():
        rec[name] = a.reshape(-1)
        if a.dtype.kind == "f" and a.size and not np.isfinite(a).all():
            dense = False
    msg = PointCloud2()
    msg.header = copy_header(header)
    msg.height, msg.width = h, w
    msg.fields = [
        PointField(
            name=name,
            offset=dtype.fields[name][1],
            datatype=_NUMPY_TO_DATATYPE[a.dtype.str[1:]],
            count=1,
        )
        for name, a in arrays.items()
    ]
    msg.is_bigendian = False
    msg.point_step = dtype.itemsize
    msg.row_step = dtype.itemsize * w
    msg.data = to_byte_array(rec)
    msg.is_dense = dense if is_dense is None else bool(is_dense)
    return msg


def read_fields(msg, names, dtype=None) -> dict:
    """Read named fields of a PointCloud2 as arrays (copies, native byte order).

    Parameters
    ----------
    msg : sensor_msgs.msg.PointCloud2
    names : iterable of str
        Fields to read; each must exist.
    dtype : numpy dtype, optional
        Convert every field to this type (e.g. ``np.float32``); default keeps
        each field's own type.

    Returns
    -------
    dict of str -> ndarray
        (height, width) arrays, or (height, width, count) for count > 1.
        An unorganized cloud gives (1, N).

    Raises
    ------
    ValueError
        A missing field (named), or a malformed message (see ``from_pointcloud2``).
    """
    if isinstance(names, str):
        names = [names]
    names = list(names)
    if not isinstance(msg, PointCloud2):
        raise TypeError(f"msg must be a sensor_msgs.msg.PointCloud2, got {type(msg).__name__}")
    if int(msg.height) * int(msg.width) == 0:
        # an empty cloud: every field is an empty array
        known = {f.name: f for f in msg.fields}
        out = {}
        for name in names:
            if name not in known:
                raise ValueError(
                    f"PointCloud2 has no field {name!r} (fields: {' '.join(known) or 'none'})"
                )
            t = _DATATYPES.get(known[name].datatype)
            if t is None:
                raise ValueError(
                    f"PointCloud2 field {name!r} has unsupported datatype {known[name].datatype}"
                )
            out[name] = np.zeros((int(msg.height), int(msg.width)), dtype=dtype or t)
        return out
    fields, buf, order = _layout(msg)
    out = {}
    for name in names:
        if name not in fields:
            raise ValueError(
                f"PointCloud2 has no field {name!r} (fields: {' '.join(fields) or 'none'})"
            )
        o, t, c = fields[name]
        view = _strided(buf, msg, o, order + t, None if c == 1 else c)
        with np.errstate(over="ignore", invalid="ignore"):  # e.g. FLOAT64 1e300 -> float32 inf
            out[name] = view.astype(np.dtype(dtype) if dtype is not None else np.dtype(t))
    return out
