"""msg_adapters: round trips, arbitrary layouts, big-endian, padding, bad messages."""

import array
import copy

import numpy as np
import pytest

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from sensor_msgs.msg import Image, PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

import msg_adapters as ma  # noqa: E402
from clothgrasp_ros import OrganizedCloud  # noqa: E402
from clothgrasp_ros.types import CameraIntrinsics  # noqa: E402

HEADER = Header(stamp=Time(sec=12, nanosec=345), frame_id="cam")
DT = {
    "f4": PointField.FLOAT32,
    "f8": PointField.FLOAT64,
    "u4": PointField.UINT32,
    "i4": PointField.INT32,
    "u1": PointField.UINT8,
    "i2": PointField.INT16,
    "u2": PointField.UINT16,
    "i1": PointField.INT8,
}


def _cloud(rng, h, w, rgb=True):
    xyz = rng.standard_normal((h, w, 3)).astype(np.float32)
    xyz[rng.random((h, w)) < 0.25] = np.nan
    return OrganizedCloud(
        xyz=xyz, rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8) if rgb else None
    )


def _build(values, layout, h, w, point_step, row_pad=0, bigendian=False):
    """Independent PointCloud2 writer: values name -> (H, W) array, layout name -> (offset, 'f4'...)."""
    order = ">" if bigendian else "<"
    dt = np.dtype(
        {
            "names": list(layout),
            "formats": [order + t for _, t in layout.values()],
            "offsets": [o for o, _ in layout.values()],
            "itemsize": point_step,
        }
    )
    rows = np.zeros((h, w * point_step + row_pad), np.uint8)
    rec = np.zeros((h, w), dt)
    for name in layout:
        rec[name] = values[name]
    rows[:, : w * point_step] = rec.view(np.uint8).reshape(h, w * point_step)
    msg = PointCloud2(
        header=HEADER,
        height=h,
        width=w,
        is_bigendian=bigendian,
        point_step=point_step,
        row_step=w * point_step + row_pad,
        is_dense=False,
    )
    msg.fields = [
        PointField(name=n, offset=o, datatype=DT[t], count=1) for n, (o, t) in layout.items()
    ]
    msg.data = array.array("B", rows.tobytes())
    return msg


def _packed(rgb, alpha=0):
    c = rgb.astype(np.uint32)
    return (np.uint32(alpha) << 24) | (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]


# ---------------------------------------------------------------- PointCloud2
@pytest.mark.parametrize("h,w", [(4, 5), (1, 17)])
@pytest.mark.parametrize("with_rgb", [True, False])
def test_pointcloud2_roundtrip(h, w, with_rgb):
    cloud = _cloud(np.random.default_rng(h * w), h, w, with_rgb)
    msg = ma.to_pointcloud2(cloud, HEADER)
    assert (msg.height, msg.width) == (h, w)
    assert [f.name for f in msg.fields] == (
        ["x", "y", "z", "rgb"] if with_rgb else ["x", "y", "z"]
    )
    assert [f.offset for f in msg.fields] == [0, 4, 8, 12][: len(msg.fields)]
    assert all(f.datatype == PointField.FLOAT32 for f in msg.fields)
    assert msg.point_step == (16 if with_rgb else 12) and msg.row_step == msg.point_step * w
    assert msg.is_dense is False and msg.is_bigendian is False
    assert (
        msg.header.frame_id == "cam"
        and msg.header.stamp.nanosec == 345
        and msg.header is not HEADER
    )
    back = ma.from_pointcloud2(msg)
    assert back == cloud
    if with_rgb:  # PCL convention: rgb float holds 0x00RRGGBB
        bits = np.frombuffer(msg.data, "<u4").reshape(h, w, 4)[..., 3]
        assert np.array_equal(bits, _packed(cloud.rgb))


def test_to_pointcloud2_dense_and_no_mutation():
    cloud = OrganizedCloud(xyz=np.ones((2, 3, 3), np.float32), rgb=np.zeros((2, 3, 3), np.uint8))
    before = cloud.xyz.copy()
    msg = ma.to_pointcloud2(cloud, HEADER)
    assert msg.is_dense is True
    assert np.array_equal(cloud.xyz, before)
    back = ma.from_pointcloud2(msg)
    msg.data[0] ^= 0xFF  # the result does not share the message's buffer
    assert back == cloud


@pytest.mark.parametrize("seed", range(12))
def test_from_pointcloud2_any_layout(seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 5)), int(rng.integers(1, 7))
    cloud = _cloud(rng, h, w)
    rgba = bool(seed % 2)
    colour = "rgba" if rgba else "rgb"
    names = ["x", "y", "z", colour, "intensity", "ring"]
    types = {
        "x": "f4",
        "y": "f4",
        "z": "f4",
        colour: "u4" if rgba else "f4",
        "intensity": "f8",
        "ring": "u2",
    }
    if seed % 3 == 0:
        types["x"] = "f8"  # mixed types take the general path
    order = list(rng.permutation(names))
    layout, off = {}, 0
    for n in order:
        off += int(rng.integers(0, 3)) * 2  # padding between fields, unaligned offsets
        layout[n] = (off, types[n])
        off += np.dtype(types[n]).itemsize
    point_step = off + int(rng.integers(0, 9))
    packed = _packed(cloud.rgb, alpha=255 if rgba else 0)
    values = {
        "x": cloud.xyz[..., 0],
        "y": cloud.xyz[..., 1],
        "z": cloud.xyz[..., 2],
        colour: packed if rgba else packed.view(np.float32),
        "intensity": rng.random((h, w)),
        "ring": rng.integers(0, 60000, (h, w)),
    }
    for big in (False, True):
        msg = _build(
            values, layout, h, w, point_step, row_pad=int(rng.integers(0, 13)), bigendian=big
        )
        before = bytes(msg.data)
        out = ma.from_pointcloud2(msg)
        assert out == cloud, (seed, big)
        assert bytes(msg.data) == before
        f = ma.read_fields(msg, ["intensity", "ring"])
        assert (
            np.array_equal(f["intensity"], values["intensity"])
            and f["intensity"].dtype == np.float64
        )
        assert np.array_equal(f["ring"], values["ring"]) and f["ring"].dtype == np.uint16
        assert f["ring"].dtype.byteorder in "=|"


def test_bigendian_fast_path_bits():
    rng = np.random.default_rng(5)
    cloud = _cloud(rng, 3, 4)
    layout = {"x": (0, "f4"), "y": (4, "f4"), "z": (8, "f4"), "rgb": (16, "f4")}
    values = {
        "x": cloud.xyz[..., 0],
        "y": cloud.xyz[..., 1],
        "z": cloud.xyz[..., 2],
        "rgb": _packed(cloud.rgb).view(np.float32),
    }
    msg = _build(values, layout, 3, 4, 32, row_pad=4, bigendian=True)
    out = ma.from_pointcloud2(msg)
    ok = cloud.valid
    assert np.array_equal(out.xyz[ok].view(np.uint32), cloud.xyz[ok].view(np.uint32))
    assert np.array_equal(out.rgb, cloud.rgb)


def _good_msg():
    return ma.to_pointcloud2(_cloud(np.random.default_rng(0), 2, 3), HEADER)


def test_bad_pointcloud2():
    m = _good_msg()
    m.data = array.array("B", bytes(m.data)[:-1])
    with pytest.raises(ValueError, match=r"data has 95 bytes, expected height \* row_step"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.row_step = 40
    with pytest.raises(ValueError, match="row_step 40 < width"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.fields = [f for f in m.fields if f.name != "y"]
    with pytest.raises(ValueError, match="no field 'y'"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.fields[3].datatype = 42
    with pytest.raises(ValueError, match="field 'rgb' has unsupported datatype 42"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.fields[2].offset = 14
    with pytest.raises(ValueError, match="field 'z'.*point_step 16"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.fields[0].count = 3
    with pytest.raises(ValueError, match="field 'x'"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.fields[3].datatype = PointField.UINT16
    with pytest.raises(ValueError, match="field 'rgb'"):
        ma.from_pointcloud2(m)
    m = _good_msg()
    m.height, m.width, m.row_step, m.data = 0, 0, 0, array.array("B")
    with pytest.raises(ValueError, match="empty"):
        ma.from_pointcloud2(m)
    with pytest.raises(TypeError, match="msg"):
        ma.from_pointcloud2(Image())
    with pytest.raises(ValueError, match="no field 'nx'"):
        ma.read_fields(_good_msg(), ["x", "nx"])


def test_make_pointcloud2_candidates_and_read_fields():
    rng = np.random.default_rng(7)
    n = 9
    cols = {
        k: rng.standard_normal(n).astype(np.float32)
        for k in ("u", "v", "x", "y", "z", "nx", "ny", "nz", "score")
    }
    msg = ma.make_pointcloud2(HEADER, cols)
    assert (msg.height, msg.width, msg.point_step) == (1, n, 36)
    assert [f.name for f in msg.fields] == list(cols)
    assert [f.offset for f in msg.fields] == list(range(0, 36, 4))
    assert msg.is_dense is True
    got = ma.read_fields(msg, list(cols))
    for k in cols:
        assert np.array_equal(got[k][0], cols[k])
    cloud = ma.from_pointcloud2(msg)  # it also reads as a cloud
    assert np.array_equal(cloud.xyz[0], np.stack([cols["x"], cols["y"], cols["z"]], -1))
    # organized, mixed dtypes, NaN -> not dense
    a = np.full((2, 3), np.nan)
    b = np.arange(6, dtype=np.uint8).reshape(2, 3)
    msg = ma.make_pointcloud2(HEADER, {"a": a, "b": b, "c": b > 2})
    assert (msg.height, msg.width, msg.point_step) == (2, 3, 10) and msg.is_dense is False
    got = ma.read_fields(msg, ["a", "b", "c"], dtype=np.float32)
    assert (
        np.isnan(got["a"]).all()
        and np.array_equal(got["b"], b)
        and got["c"].tolist() == [[0, 0, 0], [1, 1, 1]]
    )
    empty = ma.make_pointcloud2(HEADER, {k: np.zeros(0, np.float32) for k in cols})
    assert (empty.height, empty.width) == (1, 0) and len(empty.data) == 0
    assert ma.read_fields(empty, ["score"])["score"].shape == (1, 0)
    with pytest.raises(ValueError, match=r"fields\['b'\] has shape"):
        ma.make_pointcloud2(HEADER, {"a": np.zeros(3), "b": np.zeros(4)})
    with pytest.raises(ValueError, match=r"fields\['a'\]: unsupported dtype"):
        ma.make_pointcloud2(HEADER, {"a": np.zeros(3, complex)})
    with pytest.raises(ValueError, match="non-empty"):
        ma.make_pointcloud2(HEADER, {})


def test_realdata_through_pointcloud2(realdata):
    from clothgrasp_ros.io.pcd import read_pcd

    cloud = read_pcd(realdata[-1])
    back = ma.from_pointcloud2(ma.to_pointcloud2(cloud, HEADER))
    assert back == cloud
    assert np.array_equal(
        back.xyz[cloud.valid].view(np.uint32), cloud.xyz[cloud.valid].view(np.uint32)
    )


# ---------------------------------------------------------------- Image
@pytest.mark.parametrize(
    "encoding,dtype,shape",
    [
        ("mono8", np.uint8, (3, 5)),
        ("rgb8", np.uint8, (3, 5, 3)),
        ("bgr8", np.uint8, (3, 5, 3)),
        ("32FC1", np.float32, (3, 5)),
        ("16UC1", np.uint16, (3, 5)),
        ("rgba8", np.uint8, (2, 2, 4)),
    ],
)
def test_image_roundtrip(encoding, dtype, shape):
    rng = np.random.default_rng(1)
    a = (rng.random(shape) * 1000).astype(dtype)
    msg = ma.array_to_image(a, encoding, HEADER)
    assert (msg.height, msg.width, msg.encoding) == (shape[0], shape[1], encoding)
    assert msg.step == shape[1] * a.itemsize * (shape[2] if len(shape) == 3 else 1)
    assert msg.header.stamp.sec == 12
    back = ma.image_to_array(msg)
    assert back.dtype == dtype and np.array_equal(back, a)


def _padded_image(a, encoding, pad, bigendian=False):
    a = np.asarray(a)
    h, w = a.shape[:2]
    row = (
        a.reshape(h, -1)
        .astype(a.dtype.newbyteorder(">" if bigendian else "<"))
        .view(np.uint8)
        .reshape(h, -1)
    )
    buf = np.full((h, row.shape[1] + pad), 0xAB, np.uint8)
    buf[:, : row.shape[1]] = row
    return Image(
        header=HEADER,
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=bigendian,
        step=row.shape[1] + pad,
        data=array.array("B", buf.tobytes()),
    )


def test_image_padding_bigendian_and_channel_order():
    rng = np.random.default_rng(2)
    bgr = rng.integers(0, 256, (4, 3, 3), dtype=np.uint8)
    msg = _padded_image(bgr, "bgr8", pad=7)
    assert np.array_equal(ma.image_to_array(msg), bgr)
    assert np.array_equal(ma.image_to_array(msg, as_rgb=True), bgr[..., ::-1])
    rgb_msg = _padded_image(bgr, "rgb8", pad=1)
    assert np.array_equal(ma.image_to_array(rgb_msg, as_rgb=True), bgr)
    depth = rng.integers(0, 5000, (4, 3)).astype(np.uint16)
    for big in (False, True):
        m = _padded_image(depth, "16UC1", pad=2, bigendian=big)
        assert np.array_equal(ma.image_to_array(m), depth)
        f = rng.standard_normal((4, 3)).astype(np.float32)
        assert np.array_equal(
            ma.image_to_array(_padded_image(f, "32FC1", pad=4, bigendian=big)), f
        )


def test_depth_image_to_metres():
    mm = np.array([[0, 1000], [1234, 65535]], np.uint16)
    out = ma.depth_image_to_metres(ma.array_to_image(mm, "16UC1"))
    assert out.dtype == np.float32 and np.isnan(out[0, 0])
    assert np.array_equal(
        out[~np.isnan(out)], np.array([1000, 1234, 65535], np.float32) * np.float32(0.001)
    )
    f = np.array([[np.nan, 0.0], [1.5, np.inf]], np.float32)
    out = ma.depth_image_to_metres(ma.array_to_image(f, "32FC1"))
    assert np.isnan(out).tolist() == [[True, True], [False, True]] and out[1, 0] == 1.5
    assert not np.isnan(f[0, 1])  # input untouched
    with pytest.raises(ValueError, match="not a depth encoding"):
        ma.depth_image_to_metres(ma.array_to_image(np.zeros((2, 2), np.uint8), "mono8"))


def test_bad_images():
    m = ma.array_to_image(np.zeros((3, 4), np.uint8), "mono8")
    bad = copy.deepcopy(m)
    bad.data = array.array("B", bytes(11))
    with pytest.raises(ValueError, match=r"Image.data has 11 bytes, expected height \* step"):
        ma.image_to_array(bad)
    bad = copy.deepcopy(m)
    bad.step = 3
    with pytest.raises(ValueError, match="Image.step 3 < width"):
        ma.image_to_array(bad)
    bad = copy.deepcopy(m)
    bad.encoding = "yuv422"
    with pytest.raises(ValueError, match="Image.encoding 'yuv422'"):
        ma.image_to_array(bad)
    with pytest.raises(ValueError, match="encoding 'jpeg'"):
        ma.array_to_image(np.zeros((2, 2), np.uint8), "jpeg")
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\)"):
        ma.array_to_image(np.zeros((2, 2), np.uint8), "rgb8")
    with pytest.raises(TypeError, match="uint16"):
        ma.array_to_image(np.zeros((2, 2), np.float32), "16UC1")
    with pytest.raises(TypeError, match="floating"):
        ma.array_to_image(np.zeros((2, 2), np.uint8), "32FC1")


# ---------------------------------------------------------------- builders
def _rotation(q):
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def test_make_pose_array_z_into_cloth():
    rng = np.random.default_rng(3)
    normals = rng.standard_normal((20, 3))
    normals[0] = [0, 0, -2]  # facing the camera
    normals[1] = [-1, 0, 0]  # z along camera x: the other reference axis
    pos = rng.standard_normal((20, 3))
    msg = ma.make_pose_array(HEADER, pos, normals)
    assert len(msg.poses) == 20 and msg.header.frame_id == "cam"
    for p, n, pose in zip(pos, normals, msg.poses):
        r = _rotation(pose.orientation)
        assert np.allclose(r[:, 2], -n / np.linalg.norm(n), atol=1e-9)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(r), 1)
        assert [pose.position.x, pose.position.y, pose.position.z] == list(p)
    assert np.allclose(_rotation(msg.poses[0].orientation)[:, 2], [0, 0, 1])
    assert len(ma.make_pose_array(HEADER, np.zeros((0, 3)), np.zeros((0, 3))).poses) == 0
    with pytest.raises(ValueError, match="non-zero"):
        ma.make_pose_array(HEADER, pos[:1], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="positions"):
        ma.make_pose_array(HEADER, np.zeros((2, 2)), normals[:2])
    with pytest.raises(ValueError, match="rows"):
        ma.make_pose_array(HEADER, pos[:3], normals[:2])


def test_polygon_markers_camera_info():
    pts = np.array([[0, 0, 1], [0.1, 0, 1], [0.1, 0.1, 1.2]])
    poly = ma.make_polygon_stamped(HEADER, pts)
    assert [(p.x, p.y, p.z) for p in poly.polygon.points] == [
        tuple(np.float32(v) for v in r) for r in pts
    ]
    assert poly.header.frame_id == "cam"
    markers = [
        ma.sphere_marker(HEADER, "grasp", 0, pts[0], 0.03, (1, 0, 0)),
        ma.arrow_marker(HEADER, "grasp", 1, pts[0], pts[1]),
        ma.line_strip_marker(HEADER, "contour", 2, pts, closed=True),
        ma.text_marker(HEADER, "label", 3, pts[2], "neck_shirt"),
    ]
    arr = ma.make_marker_array(markers)
    assert [m.action for m in arr.markers] == [Marker.DELETEALL] + [Marker.ADD] * 4
    assert [m.type for m in arr.markers[1:]] == [
        Marker.SPHERE,
        Marker.ARROW,
        Marker.LINE_STRIP,
        Marker.TEXT_VIEW_FACING,
    ]
    assert len(arr.markers[3].points) == 4 and arr.markers[4].text == "neck_shirt"
    assert arr.markers[0].header.frame_id == "cam" and arr.markers[1].color.a == 1.0
    assert len(ma.make_marker_array([], header=HEADER).markers) == 1
    with pytest.raises(ValueError, match="color"):
        ma.sphere_marker(HEADER, "x", 0, pts[0], color=(2, 0, 0))
    intr = CameraIntrinsics(fx=520.0, fy=521.0, cx=320.5, cy=240.25, width=640, height=480)
    info = ma.make_camera_info(HEADER, intr)
    assert list(info.k) == [520.0, 0, 320.5, 0, 521.0, 240.25, 0, 0, 1]
    assert list(info.p) == [520.0, 0, 320.5, 0, 0, 521.0, 240.25, 0, 0, 0, 1, 0]
    assert list(info.r) == [1, 0, 0, 0, 1, 0, 0, 0, 1] and list(info.d) == []
    assert (info.width, info.height, info.distortion_model) == (640, 480, "plumb_bob")
    with pytest.raises(TypeError, match="intrinsics"):
        ma.make_camera_info(HEADER, (525, 525))
