"""Fuzzing msg_adapters: mutated PointCloud2 / Image messages give a result or a ValueError naming the field.

Each case is a message built from a valid one (32 x 24, every layout the
adapters accept) with one or two of its fields changed: fields' names,
datatypes, offsets, counts; ``data`` short or long; ``point_step`` /
``row_step`` / ``step`` mismatches; zero and huge ``width * height`` with tiny
data; the big-endian flag; NaN / Inf values.  The function either returns a
well-formed result or raises ``ValueError`` whose message names the message
field that is wrong; no other exception, and no allocation beyond a small
bound (``tracemalloc``; a hostile header never makes the adapter allocate the
size it claims).
"""

from __future__ import annotations

import array
import collections
import tracemalloc
import warnings

import numpy as np
import pytest

pytest.importorskip("rclpy")

from sensor_msgs.msg import Image, PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

import msg_adapters as ma  # noqa: E402
from clothgrasp_ros.types import OrganizedCloud  # noqa: E402

H, W = 24, 32
U32 = 2**32 - 1
#: Largest allocation of one call (bytes): the valid results are ~ 10-40 kB.
PEAK_LIMIT = 4 << 20
DATATYPES = (
    PointField.INT8,
    PointField.UINT8,
    PointField.INT16,
    PointField.UINT16,
    PointField.INT32,
    PointField.UINT32,
    PointField.FLOAT32,
    PointField.FLOAT64,
)


def _copy_pc(msg, **changes) -> PointCloud2:
    out = PointCloud2(
        header=Header(frame_id="cam"),
        height=msg.height,
        width=msg.width,
        is_bigendian=msg.is_bigendian,
        point_step=msg.point_step,
        row_step=msg.row_step,
        is_dense=msg.is_dense,
        fields=[
            PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
            for f in msg.fields
        ],
    )
    out.data = array.array("B", bytes(msg.data))
    for k, v in changes.items():
        if k == "data":
            v = array.array("B", bytes(v))
        setattr(out, k, v)
    return out


def _with_field(msg, field_name, **changes):
    fields = [
        PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
        for f in msg.fields
    ]
    for f in fields:
        if f.name == field_name:
            for k, v in changes.items():
                setattr(f, k, v)
    return _copy_pc(msg, fields=fields)


def base_clouds(rng):
    xyz = rng.standard_normal((H, W, 3)).astype(np.float32)
    xyz[rng.random((H, W)) < 0.2] = np.nan
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    specials = xyz.copy()
    specials[::2] = np.inf
    specials[1::3, :, 1] = -np.inf
    return [
        OrganizedCloud(xyz=xyz, rgb=rgb),
        OrganizedCloud(xyz=xyz),
        OrganizedCloud(xyz=specials, rgb=rgb),
        OrganizedCloud(xyz=np.full((H, W, 3), np.nan, np.float32), rgb=rgb),
    ]


def base_pointclouds(rng):
    """Valid messages: PCL layout (with/without rgb), float64 fields, padded rows, shuffled offsets, unorganized."""
    msgs = [ma.to_pointcloud2(c, Header(frame_id="cam")) for c in base_clouds(rng)]
    xyz = rng.standard_normal((H, W, 3))
    msgs.append(
        ma.make_pointcloud2(
            Header(),
            {
                "x": xyz[..., 0],
                "y": xyz[..., 1],
                "z": xyz[..., 2],
                "intensity": rng.random((H, W)).astype(np.float32),
            },
        )
    )
    msgs.append(
        ma.make_pointcloud2(
            Header(),
            {
                "z": xyz[..., 2].astype(np.float32),
                "rgb": np.zeros((H, W), np.uint32),
                "x": xyz[..., 0].astype(np.int16),
                "y": xyz[..., 1].astype(np.uint8),
            },
        )
    )
    flat = ma.to_pointcloud2(
        OrganizedCloud(xyz=xyz.reshape(1, H * W, 3).astype(np.float32)), Header()
    )
    msgs.append(flat)
    padded = msgs[0]
    data = np.frombuffer(bytes(padded.data), np.uint8).reshape(H, -1)
    data = np.concatenate([data, np.zeros((H, 8), np.uint8)], 1)
    msgs.append(_copy_pc(padded, row_step=padded.row_step + 8, data=data.tobytes()))
    return msgs


def pointcloud2_cases(rng):
    """(family, name, msg, words) -- ``words``: one of them must appear in a ValueError's message."""
    cases = []
    for b, msg in enumerate(base_pointclouds(rng)):
        t = f"pc{b}"
        ps, rs, n = msg.point_step, msg.row_step, len(msg.data)
        cases.append(("valid", t, msg, ()))
        cases.append(("valid", t + "_bigendian", _copy_pc(msg, is_bigendian=True), ()))
        cases.append(("valid", t + "_dense_flag", _copy_pc(msg, is_dense=not msg.is_dense), ()))
        # data length
        for i, d in enumerate(
            [
                b"",
                bytes(msg.data)[:-1],
                bytes(msg.data)[: n // 2],
                bytes(msg.data) + b"\0",
                bytes(msg.data) * 2,
                bytes(ps),
            ]
        ):
            cases.append(("data", f"{t}_data{i}", _copy_pc(msg, data=d), ("data",)))
        # geometry
        geo = [
            dict(point_step=0),
            dict(point_step=1),
            dict(point_step=ps - 1),
            dict(point_step=ps + 1),
            dict(point_step=U32),
            dict(row_step=0),
            dict(row_step=rs - 1),
            dict(row_step=rs + 1),
            dict(row_step=U32),
            dict(height=0),
            dict(width=0),
            dict(height=0, width=0, data=b""),
            dict(height=U32),
            dict(width=U32),
            dict(height=U32, width=U32),
            dict(height=msg.width, width=msg.height),
            dict(height=msg.height * 2),
            dict(width=msg.width + 1),
            dict(height=1, width=1),
            dict(height=U32, row_step=0, data=b""),
            dict(width=U32 // ps + 1, height=1),
            dict(width=2**28, height=2**28, row_step=ps * 2**28),
        ]
        for i, g in enumerate(geo):
            words = ("point_step", "row_step", "data", "height", "width", "empty", "field")
            cases.append(("geometry", f"{t}_geo{i}", _copy_pc(msg, **g), words))
        # fields
        names = [f.name for f in msg.fields]
        cases.append(("fields", f"{t}_nofields", _copy_pc(msg, fields=[]), ("'x'",)))
        for name in names:
            fw = (f"'{name}'", "data", "point_step")
            for dt in (0, 9, 255) + DATATYPES:
                cases.append(
                    ("fields", f"{t}_{name}_dt{dt}", _with_field(msg, name, datatype=dt), fw)
                )
            for off in (1, 3, ps - 1, ps, ps + 4, 2**31, U32):
                cases.append(
                    ("fields", f"{t}_{name}_off{off}", _with_field(msg, name, offset=off), fw)
                )
            for cnt in (0, 2, 3, 1000, U32):
                cases.append(
                    ("fields", f"{t}_{name}_count{cnt}", _with_field(msg, name, count=cnt), fw)
                )
            cases.append(
                (
                    "fields",
                    f"{t}_{name}_renamed",
                    _with_field(msg, name, name=name.upper()),
                    fw + ("'x'", "'y'", "'z'"),
                )
            )
            cases.append(
                (
                    "fields",
                    f"{t}_{name}_empty_name",
                    _with_field(msg, name, name=""),
                    fw + ("'x'", "'y'", "'z'"),
                )
            )
            fields = list(_copy_pc(msg).fields)
            dup = fields + [PointField(name=name, offset=0, datatype=PointField.FLOAT32, count=1)]
            cases.append(("fields", f"{t}_{name}_dup", _copy_pc(msg, fields=dup), fw))
        # values: random bytes with the valid geometry (NaN, Inf, denormals, anything)
        for i in range(4):
            cases.append(
                (
                    "values",
                    f"{t}_rand{i}",
                    _copy_pc(msg, data=rng.integers(0, 256, n, dtype=np.uint8).tobytes()),
                    (),
                )
            )
        cases.append(("values", f"{t}_ff", _copy_pc(msg, data=b"\xff" * n), ()))
    return cases


def image_cases(rng):
    cases = []
    bases = [
        ma.array_to_image(rng.integers(0, 256, (H, W, 3), dtype=np.uint8), "rgb8"),
        ma.array_to_image(rng.integers(0, 256, (H, W, 3), dtype=np.uint8), "bgr8"),
        ma.array_to_image(rng.integers(0, 256, (H, W, 4), dtype=np.uint8), "bgra8"),
        ma.array_to_image(rng.integers(0, 256, (H, W), dtype=np.uint8), "mono8"),
        ma.array_to_image(rng.integers(0, 5000, (H, W), dtype=np.uint16), "16UC1"),
        ma.array_to_image(rng.integers(0, 5000, (H, W), dtype=np.uint16), "mono16"),
        ma.array_to_image(
            np.where(rng.random((H, W)) < 0.3, np.nan, rng.random((H, W))).astype(np.float32),
            "32FC1",
        ),
        ma.array_to_image(
            np.array([[np.inf, -np.inf, np.nan, 0.0, -1.0, 3.4e38]] * H, np.float32), "32FC1"
        ),
    ]

    def img(base, **ch):
        m = Image(
            header=Header(),
            height=base.height,
            width=base.width,
            encoding=base.encoding,
            is_bigendian=base.is_bigendian,
            step=base.step,
        )
        m.data = array.array("B", bytes(base.data))
        for k, v in ch.items():
            setattr(m, k, array.array("B", bytes(v)) if k == "data" else v)
        return m

    for b, base in enumerate(bases):
        t = f"img{b}_{base.encoding}"
        n, step = len(base.data), base.step
        cases.append(("valid", t, img(base), ()))
        cases.append(("valid", t + "_bigendian", img(base, is_bigendian=1), ()))
        padded = np.concatenate(
            [
                np.frombuffer(bytes(base.data), np.uint8).reshape(base.height, -1),
                np.zeros((base.height, 3), np.uint8),
            ],
            1,
        ).tobytes()
        cases.append(("valid", t + "_odd_padding", img(base, step=step + 3, data=padded), ()))
        for i, d in enumerate(
            [b"", bytes(base.data)[:-1], bytes(base.data) + b"\0", bytes(base.data)[: n // 3]]
        ):
            cases.append(("data", f"{t}_data{i}", img(base, data=d), ("data",)))
        for i, g in enumerate(
            [
                dict(step=0),
                dict(step=step - 1),
                dict(step=step + 1),
                dict(step=U32),
                dict(height=0),
                dict(width=0),
                dict(height=0, width=0, data=b""),
                dict(height=U32),
                dict(width=U32),
                dict(height=U32, width=U32, step=U32),
                dict(width=base.width + 1),
                dict(height=U32, step=0, data=b""),
                dict(height=0, width=U32, step=U32, data=b""),
            ]
        ):
            cases.append(
                ("geometry", f"{t}_geo{i}", img(base, **g), ("step", "data", "width", "height"))
            )
        for i, enc in enumerate(
            ["", "RGB8", "rgb16", "32FC3", "bayer_rggb8", "yuv422", "\u00e9", "64FC1"]
        ):
            cases.append(("encoding", f"{t}_enc{i}", img(base, encoding=enc), ("encoding",)))
        for enc in (
            ma.IMAGE_ENCODINGS
        ):  # another valid encoding on the same bytes: a result or a data/step error
            cases.append(
                (
                    "encoding",
                    f"{t}_as_{enc}",
                    img(base, encoding=enc),
                    ("step", "data", "encoding"),
                )
            )
    return cases


class _Result:
    def __init__(self):
        self.failures = []
        self.outcomes = collections.Counter()


def _check(res, family, name, func, arg, words):
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter(
                "error", RuntimeWarning
            )  # a node's log must not fill with numpy warnings
            out = func(arg)
    except ValueError as exc:
        res.outcomes[family, "error"] += 1
        if words and not any(w in str(exc) for w in words):
            res.failures.append(f"{name}: ValueError not naming {words}: {exc}")
    except Exception as exc:  # noqa: BLE001 - the point of the test
        res.failures.append(f"{name}: {type(exc).__name__}: {exc}")
    else:
        res.outcomes[family, "result"] += 1
        if family in ("data", "geometry") and words == ("data",):
            res.failures.append(
                f"{name}: accepted a message whose data does not match its geometry"
            )
        bad = _bad_result(out)
        if bad:
            res.failures.append(f"{name}: {bad}")
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    if peak > PEAK_LIMIT:
        res.failures.append(f"{name}: allocated {peak} bytes")


def _bad_result(out):
    if isinstance(out, OrganizedCloud):
        return (
            None
            if out.xyz.dtype == np.float32 and out.xyz.ndim == 3
            else f"bad cloud {out.xyz.dtype}"
        )
    if isinstance(out, dict):
        return (
            None
            if all(isinstance(v, np.ndarray) for v in out.values())
            else "read_fields: not arrays"
        )
    if isinstance(out, np.ndarray):
        return None if out.flags.c_contiguous else "image not contiguous"
    return f"returned {type(out).__name__}"


def test_pointcloud2_fuzz():
    rng = np.random.default_rng(0)
    cases = pointcloud2_cases(rng)
    assert len(cases) >= 500
    res = _Result()
    for family, name, msg, words in cases:
        _check(res, family, name, ma.from_pointcloud2, msg, words)
        present = [f.name for f in msg.fields][:3] or ["x"]
        _check(
            res, family, name + ":read_fields", lambda m: ma.read_fields(m, present), msg, words
        )
        _check(
            res,
            family,
            name + ":read_fields_f32",
            lambda m: ma.read_fields(m, present, dtype=np.float32),
            msg,
            words,
        )
    assert not res.failures, "\n".join(res.failures[:25])
    # every family saw both answers where both are possible
    assert res.outcomes["valid", "result"] > 0 and res.outcomes["geometry", "error"] > 0
    assert res.outcomes["fields", "error"] > 0 and res.outcomes["fields", "result"] > 0


def test_pointcloud2_missing_field_is_named():
    msg = base_pointclouds(np.random.default_rng(1))[0]
    with pytest.raises(ValueError, match="'nope'"):
        ma.read_fields(msg, ["x", "nope"])
    with pytest.raises(ValueError, match="'z'"):
        ma.from_pointcloud2(_with_field(msg, "z", name="depth"))


def test_image_fuzz():
    rng = np.random.default_rng(0)
    cases = image_cases(rng)
    assert len(cases) >= 200
    res = _Result()
    for family, name, msg, words in cases:
        _check(res, family, name, ma.image_to_array, msg, words)
        _check(res, family, name + ":rgb", lambda m: ma.image_to_array(m, as_rgb=True), msg, words)
        if msg.encoding in ("16UC1", "mono16", "32FC1"):
            _check(res, family, name + ":depth", ma.depth_image_to_metres, msg, words)
        elif family == "valid":
            _check(res, family, name + ":depth", ma.depth_image_to_metres, msg, ("encoding",))
    assert not res.failures, "\n".join(res.failures[:25])


def test_depth_values_are_metres_or_nan():
    """NaN, Inf, 0 and negative depths all become NaN; finite positive ones stay."""
    rng = np.random.default_rng(0)
    for _, name, msg, _ in image_cases(rng):
        if msg.encoding not in ("16UC1", "mono16", "32FC1"):
            continue
        try:
            d = ma.depth_image_to_metres(msg)
        except ValueError:
            continue
        assert d.dtype == np.float32
        assert not np.any(np.isinf(d)), name
        assert not np.any(d <= 0), name


def test_depth_arrays():
    for a in (np.zeros((2, 3, 1), np.float32), np.zeros(5, np.uint16), np.zeros((0, 0, 0))):
        with pytest.raises(ValueError, match="image"):
            ma.depth_image_to_metres(a)
    with pytest.raises(TypeError, match="uint16"):
        ma.depth_image_to_metres(np.zeros((2, 2), np.int32))
    out = ma.depth_image_to_metres(np.array([[np.inf, -1.0, 0.0, 1.5]], np.float64))
    assert np.isnan(out[0, :3]).all() and out[0, 3] == np.float32(1.5)
