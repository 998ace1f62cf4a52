"""keypart_node, wrinkle_node, grasp_node and the bringup graph, in-process (private Context each).

The key-part model of these tests (``nodes_fixtures.model_path``) is made from
a few synthetic samples: the descriptors of their annotated key parts only
(no ``none`` class, k = 1), so every frame gives a detection and the graph's
PoseArray can be compared with ``GraspDetector.detect`` on the same file.
"""

import dataclasses
import os
import pathlib

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PolygonStamped, PoseArray  # noqa: E402
from nodes_fixtures import PAPER, model_path, paper_parameters, synth_dir  # noqa: E402,F401  (fixtures)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import ctx, spin_until  # noqa: E402,F401  (ctx: fixture)
from sensor_msgs.msg import CameraInfo, Image, PointCloud2  # noqa: E402
from std_msgs.msg import Float32, Header  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

import msg_adapters  # noqa: E402
from clothgrasp_ros import OrganizedCloud  # noqa: E402
from clothgrasp_ros.io.params import read_params_file  # noqa: E402
from clothgrasp_ros.io.pcd import read_pcd  # noqa: E402
from clothgrasp_ros.nodes import params as P  # noqa: E402
from clothgrasp_ros.nodes.bringup import make_graph  # noqa: E402
from clothgrasp_ros.nodes.common import PUBLISHER_QOS, NodeError  # noqa: E402
from clothgrasp_ros.nodes.grasp_node import GraspNode, decode_candidates, grasp_markers  # noqa: E402
from clothgrasp_ros.nodes.keypart_node import KeypartNode, contour_points_3d, load_model  # noqa: E402
from clothgrasp_ros.nodes.ros_args import check_ros_args  # noqa: E402
from clothgrasp_ros.nodes.wrinkle_node import CANDIDATE_FIELDS, WrinkleNode, candidates_message  # noqa: E402
from clothgrasp_ros.perception import labels as L  # noqa: E402
from clothgrasp_ros.perception.config import GraspDetectorConfig  # noqa: E402
from clothgrasp_ros.perception.grasp.select import grasp_orientations, select_grasps  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402
from clothgrasp_ros.perception.results import GraspResult  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = pathlib.Path(__file__).resolve().parents[1]
YAML = ROOT / "config" / "clothgrasp.yaml"
FRAME = f"test_nodes_frame_{os.getpid()}"
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


# ---------------------------------------------------------------------- fixtures
class Probe:
    """Records messages of ``topics`` (name -> type) whose frame_id is ours, by topic."""

    def __init__(self, context, topics, frame_id=FRAME):
        self.node = rclpy.create_node("test_probe", context=context)
        self.got = {t: [] for t in topics}
        for topic, cls in topics.items():
            self.node.create_subscription(cls, topic, self._keep(topic, frame_id), RELIABLE)

    def _keep(self, topic, frame_id):
        def cb(m):
            header = (
                m.markers[0].header
                if isinstance(m, MarkerArray) and m.markers
                else getattr(m, "header", None)
            )
            if header is None or header.frame_id == frame_id:
                self.got[topic].append(m)

        return cb


def stamp_of(msg):
    return (msg.header.stamp.sec, msg.header.stamp.nanosec)


def _header(sec=1, nsec=0, frame=FRAME):
    h = Header(frame_id=frame)
    h.stamp.sec, h.stamp.nanosec = sec, nsec
    return h


# ---------------------------------------------------------------------- the chain
def test_chain_one_executor_equals_detector(ctx, synth_dir, model_path):
    """replay -> keypart + wrinkle -> grasp in one executor: the poses of GraspDetector.detect."""
    pcd = str(
        sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3]
    )  # not a training sample of the model
    nodes = make_graph(
        ctx,
        with_replay=True,
        overrides={
            "replay_node": [
                Parameter("path", value=pcd),
                Parameter("rate_hz", value=1.0),
                Parameter("frame_id", value=FRAME),
            ],
            "keypart_node": [
                *paper_parameters(model_path),
                Parameter("debug", value=True),
            ],
        },
        diagnostics_period_s=0.0,
    )
    topics = {
        "/clothgrasp/grasp_points": PoseArray,
        "/clothgrasp/markers": MarkerArray,
        "/camera/rgb/camera_info": CameraInfo,
        "/clothgrasp/keypart/mask": Image,
        "/clothgrasp/keypart/contour": PolygonStamped,
        "/clothgrasp/wrinkles/candidates": PointCloud2,
        "/clothgrasp/debug/candidates": Image,
        "/clothgrasp/debug/entropy": Image,
    }
    probe = Probe(ctx, topics)
    rough = []
    probe.node.create_subscription(Float32, "/clothgrasp/roughness", rough.append, RELIABLE)
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes + [probe.node]:
        ex.add_node(n)
    try:
        assert [n.get_name() for n in nodes] == [
            "replay_node",
            "keypart_node",
            "wrinkle_node",
            "grasp_node",
        ]
        assert (
            nodes[1]._sub is None and nodes[2]._sub is None
        )  # one shared subscription (bringup.share_input)
        got = probe.got
        assert spin_until(
            ex, lambda: got["/clothgrasp/grasp_points"] and got["/clothgrasp/markers"], timeout=60
        )
        poses = got["/clothgrasp/grasp_points"][0]
        sent = {stamp_of(m) for m in got["/camera/rgb/camera_info"]}
        assert stamp_of(poses) in sent and poses.header.frame_id == FRAME  # the input's header
        cloud = read_pcd(pcd)
        keypart = nodes[1]
        det = GraspDetector(keypart.config, model=load_model(model_path, keypart.config)).detect(
            cloud
        )
        assert det.label is not None and len(det.grasp.xyz) == 2
        pos = np.array([[p.position.x, p.position.y, p.position.z] for p in poses.poses])
        quat = np.array(
            [
                [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                for p in poses.poses
            ]
        )
        np.testing.assert_array_equal(
            pos, det.grasp.xyz.astype(np.float64)
        )  # same float32 points, exactly
        np.testing.assert_allclose(quat, grasp_orientations(det.grasp.normals), atol=1e-12)
        # every output of that frame carries the cloud's header; the mask is the detector's
        for topic in (
            "/clothgrasp/keypart/mask",
            "/clothgrasp/keypart/contour",
            "/clothgrasp/wrinkles/candidates",
            "/clothgrasp/debug/candidates",
            "/clothgrasp/debug/entropy",
        ):
            assert spin_until(
                ex, lambda: any(stamp_of(m) == stamp_of(poses) for m in got[topic]), 10
            ), topic
        mask_msg = next(
            m for m in got["/clothgrasp/keypart/mask"] if stamp_of(m) == stamp_of(poses)
        )
        np.testing.assert_array_equal(
            msg_adapters.image_to_array(mask_msg), det.keypart.label_mask
        )
        cand = next(
            m for m in got["/clothgrasp/wrinkles/candidates"] if stamp_of(m) == stamp_of(poses)
        )
        assert [f.name for f in cand.fields] == list(CANDIDATE_FIELDS) and cand.height == 1
        assert cand.width == len(det.wrinkles.rc)
        assert rough and rough[0].data == pytest.approx(det.roughness["entropy"], rel=1e-6)
        overlay = next(
            m for m in got["/clothgrasp/debug/candidates"] if stamp_of(m) == stamp_of(poses)
        )
        assert overlay.encoding == "rgb8" and (overlay.height, overlay.width) == cloud.shape
        # markers: DELETEALL, two spheres + two arrows ending at the points, the contour, the label
        ma = next(
            m for m in got["/clothgrasp/markers"] if stamp_of(m.markers[0]) == stamp_of(poses)
        )
        assert ma.markers[0].action == Marker.DELETEALL
        by_ns = {}
        for m in ma.markers[1:]:
            by_ns.setdefault(m.ns, []).append(m)
        assert len(by_ns["grasp_points"]) == 2 and len(by_ns["approach"]) == 2
        for arrow, p in zip(by_ns["approach"], pos):
            np.testing.assert_allclose(
                [arrow.points[1].x, arrow.points[1].y, arrow.points[1].z], p
            )
        assert by_ns["label"][0].text == det.label
        # the contour comes from keypart_node's PolygonStamped; a late one makes
        # a second MarkerArray
        assert spin_until(
            ex,
            lambda: any(
                "keypart_contour" in {m.ns for m in a.markers} for a in got["/clothgrasp/markers"]
            ),
            10,
        )
        polygon = next(
            m for m in got["/clothgrasp/keypart/contour"] if stamp_of(m) == stamp_of(poses)
        )
        want = contour_points_3d(det.keypart.contour_rc, cloud.xyz)
        have = np.array([[p.x, p.y, p.z] for p in polygon.polygon.points])
        np.testing.assert_allclose(have, want, atol=1e-6)
        assert len(have) >= 3
        assert nodes[3].stats.frames_out >= 1 and nodes[3].counts["pairs"] >= 1
        assert nodes[1].last_prep is not None  # what wrinkle_node reused
    finally:
        ex.shutdown()
        for n in nodes + [probe.node]:
            n.destroy_node()


# ---------------------------------------------------------------------- parameters
def _yaml_values():
    sections = read_params_file(YAML)
    return sections["/**"], sections


def test_yaml_equals_config_defaults_and_declared_parameters(ctx, model_path):
    shared, sections = _yaml_values()
    defaults = GraspDetectorConfig().to_dict()
    assert (
        shared == defaults
    )  # every detector field, same value (tools/update_params_yaml.py rewrites it)
    specs = P.known_node_specs()
    for node, table in specs.items():
        names = {s.name for s in table}
        assert set(sections[node]) <= names, node
        # every parameter of every node is in the file, in its section or in /**
        assert names <= set(sections[node]) | set(shared), node
        for s in table:
            want = sections[node].get(s.name, shared.get(s.name))
            assert want == s.default, (node, s.name)


def test_nodes_use_the_params_file(tmp_path, model_path):
    """--params-file applies /** to every node and each section to its node."""
    text = (
        YAML.read_text()
        .replace("entropy_bins: 64", "entropy_bins: 32")
        .replace("ring_px: 20", "ring_px: 12")
        .replace("cache_size: 10", "cache_size: 4")
        .replace("roughness_variant: entropy", "roughness_variant: mean")
    )
    path = tmp_path / "p.yaml"
    path.write_text(text)
    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "--params-file", str(path)])
    nodes = make_graph(context, with_replay=False, shared_input=False, diagnostics_period_s=0.0)
    try:
        keypart, wrinkle, grasp = nodes
        assert (
            keypart.get_parameter("entropy_bins").value == 32 and keypart.config.entropy_bins == 32
        )
        assert keypart.detector.config.entropy_bins == 32
        assert grasp.params["ring_px"] == 12 and grasp.params["cache_size"] == 4
        assert wrinkle.params["roughness_variant"] == "mean"
        assert wrinkle.config.frangi_sigmas == (2.0, 3.0, 4.0, 5.0)
        assert wrinkle.get_parameter("frangi_sigmas").value == [2.0, 3.0, 4.0, 5.0]
        assert not keypart.has_parameter("frangi_sigmas") and not grasp.has_parameter(
            "entropy_bins"
        )
        sections = read_params_file(path)
        assert keypart.params["model_path"] == ""  # the bundled model
        assert keypart._sub is not None and wrinkle._sub is not None
        for node in nodes:
            want = dict(sections["/**"], **sections[node.get_name()])
            for name in node.params:
                if name in want:
                    assert node.get_parameter(name).value == want[name], (node.get_name(), name)
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def test_refused_parameters_keep_the_old_value(ctx, model_path, tmp_path):
    keypart = KeypartNode(
        context=ctx,
        parameter_overrides=paper_parameters(model_path),
        diagnostics_period_s=0.0,
    )
    wrinkle = WrinkleNode(context=ctx, diagnostics_period_s=0.0)
    grasp = GraspNode(context=ctx, diagnostics_period_s=0.0)
    try:
        desc = keypart.describe_parameter("entropy_bins")
        assert (
            desc.integer_range[0].from_value == 2
            and desc.integer_range[0].to_value == 256
            and desc.description
        )
        assert keypart.describe_parameter("cloud_topic").read_only
        bad = [
            (keypart, Parameter("entropy_bins", value=1000)),
            (keypart, Parameter("entropy_bins", value=8.0)),
            (keypart, Parameter("contour_method", value="blob")),
            (keypart, Parameter("cloud_topic", value="/x")),
            (wrinkle, Parameter("frangi_sigmas", value=[0.1, 2.0])),
            (wrinkle, Parameter("frangi_sigmas", value=[])),
            (wrinkle, Parameter("roughness_variant", value="max")),
            (wrinkle, Parameter("wrinkle_threshold_rel", value=float("nan"))),
            (grasp, Parameter("pair_timeout_s", value=0.0)),
            (grasp, Parameter("cache_size", value=0)),
        ]
        before = {id(n): (dict(n.params), n.config) for n, _ in bad}
        for node, p in bad:
            (result,) = node.set_parameters([p])
            # rclpy refuses a wrong type itself ("Wrong parameter type ...");
            # our validators name the parameter
            assert not result.successful and (
                p.name in result.reason or "type" in result.reason
            ), (p.name, result.reason)
        for node, _ in bad:
            params, config = before[id(node)]
            assert node.params == params and node.config == config
            assert all(node.get_parameter(k).value == v for k, v in params.items())
        # a missing or corrupt model is refused; the old one stays
        model = keypart.detector.model
        (bad_file,) = keypart.set_parameters(
            [Parameter("model_path", value=str(tmp_path / "missing.npz"))]
        )
        assert not bad_file.successful and "missing.npz" in bad_file.reason
        (tmp_path / "corrupt.npz").write_bytes(b"PK\x03\x04 not a zip")
        (bad_file,) = keypart.set_parameters(
            [Parameter("model_path", value=str(tmp_path / "corrupt.npz"))]
        )
        assert not bad_file.successful and "corrupt.npz" in bad_file.reason
        assert keypart.detector.model is model and keypart.params["model_path"] == model_path
        # accepted changes rebuild the detector's config
        (ok,) = wrinkle.set_parameters([Parameter("frangi_sigmas", value=[1.0, 2.5])])
        assert ok.successful and wrinkle.config.frangi_sigmas == (1.0, 2.5)
        assert wrinkle.detector.config.frangi_sigmas == (1.0, 2.5)
        (ok,) = keypart.set_parameters([Parameter("max_candidates", value=3)])
        assert (
            ok.successful
            and keypart.detector.config.max_candidates == 3
            and keypart.detector.model is model
        )
        (ok,) = grasp.set_parameters([Parameter("ring_px", value=7)])
        assert ok.successful and grasp.config.ring_px == 7
    finally:
        for n in (keypart, wrinkle, grasp):
            n.destroy_node()


def _write(path, data):
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_params_file_checks(tmp_path):
    """Unknown keys, bad values and types in a params file: one message naming the file and the key."""
    specs = P.known_node_specs()
    mine = {"keypart_node": specs["keypart_node"]}
    ok = _write(
        tmp_path / "ok.yaml",
        {
            "/**": {"ros__parameters": {"entropy_bins": 32, "use_sim_time": False}},
            "keypart_node": {"ros__parameters": {"debug": True}},
            "some_other_node": {"ros__parameters": {"anything": 1}},
        },
    )
    check_ros_args(["x", "--ros-args", "--params-file", ok, "-p", "max_wrinkles:=10"], mine, specs)
    cases = [
        (
            {"keypart_node": {"ros__parameters": {"entropy_binz": 3}}},
            "unknown parameter 'entropy_binz'",
        ),
        (
            {"keypart_node": {"ros__parameters": {"frangi_alpha": 0.3}}},
            "unknown parameter 'frangi_alpha'",
        ),
        ({"/**": {"ros__parameters": {"ring_pix": 3}}}, "unknown parameter 'ring_pix'"),
        (
            {"/**": {"ros__parameters": {"entropy_bins": 1000}}},
            "'entropy_bins' = 1000 is out of range",
        ),
        (
            {"/ns/keypart_node": {"ros__parameters": {"voxel_leaf_size": 1}}},
            "'voxel_leaf_size' must be a float",
        ),
        (
            {"/**": {"ros__parameters": {"frangi_sigmas": [2, 3]}}},
            "'frangi_sigmas' must be a list of floats",
        ),
        ({"/**": {"ros__parameters": {"frangi_sigmas": [0.1]}}}, "frangi_sigmas"),
        (
            {"keypart_node": {"ros__parameters": {"contour_method": "blob"}}},
            "'blob' is not one of 'snake'",
        ),
    ]
    for i, (data, message) in enumerate(cases):
        path = _write(tmp_path / f"bad{i}.yaml", data)
        with pytest.raises(NodeError) as err:
            check_ros_args(["x", "--ros-args", "--params-file", path], mine, specs)
        assert path in str(err.value) and message in str(err.value), (data, str(err.value))
    with pytest.raises(NodeError, match="missing.yaml: no such parameter file"):
        check_ros_args(
            ["x", "--ros-args", "--params-file", str(tmp_path / "missing.yaml")], mine, specs
        )
    (tmp_path / "broken.yaml").write_text("a: [1,\n")
    with pytest.raises(NodeError, match="broken.yaml: not valid YAML"):
        check_ros_args(["--ros-args", "--params-file", str(tmp_path / "broken.yaml")], mine, specs)
    with pytest.raises(NodeError, match="-p entropy_binz:=3: unknown parameter"):
        check_ros_args(["--ros-args", "-p", "entropy_binz:=3"], mine, specs)
    with pytest.raises(NodeError, match="out of range"):
        check_ros_args(["--ros-args", "-p", "keypart_node:entropy_bins:=1"], mine, specs)
    # -r __node:=other renames the section the node reads
    renamed = _write(tmp_path / "renamed.yaml", {"other": {"ros__parameters": {"bogus": 1}}})
    with pytest.raises(NodeError, match="bogus"):
        check_ros_args(
            ["--ros-args", "-r", "__node:=other", "--params-file", renamed], mine, specs
        )


def test_model_errors(tmp_path, model_path):
    paper = GraspDetectorConfig(**PAPER)  # the k-NN model files of the paper's chain
    with pytest.raises(NodeError, match=r"model_path .*missing\.npz: no such model file"):
        load_model(str(tmp_path / "missing.npz"), paper)
    (tmp_path / "corrupt.npz").write_bytes(b"\x00" * 64)
    with pytest.raises(
        NodeError, match=r"model_path .*corrupt\.npz: not a valid clothgrasp model"
    ):
        load_model(str(tmp_path / "corrupt.npz"), paper)
    with np.load(model_path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["params"] = np.array(
        str(arrays["params"]).replace("clothgrasp-model/1", "clothgrasp-model/99")
    )
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(NodeError, match=r"v99\.npz: .*format version 'clothgrasp-model/99'"):
        load_model(str(tmp_path / "v99.npz"), paper)


# ---------------------------------------------------------------------- bad messages
def _bad_clouds():
    good = msg_adapters.to_pointcloud2(
        OrganizedCloud(xyz=np.ones((4, 5, 3), np.float32)), _header()
    )
    wrong_fields = msg_adapters.make_pointcloud2(
        _header(), {"a": np.zeros(6, np.float32), "b": np.zeros(6, np.float32)}
    )
    short = msg_adapters.to_pointcloud2(
        OrganizedCloud(xyz=np.ones((4, 5, 3), np.float32)), _header()
    )
    short.data = short.data[:-5]
    bad_type = msg_adapters.to_pointcloud2(
        OrganizedCloud(xyz=np.ones((4, 5, 3), np.float32)), _header()
    )
    bad_type.fields[0].datatype = 99
    return good, [wrong_fields, short, bad_type]


def test_bad_clouds_dropped_then_next_frame_processed(ctx, model_path, synth_dir):
    """Over DDS: each malformed cloud is logged and dropped, the next good frame is processed."""
    keypart = KeypartNode(
        context=ctx,
        parameter_overrides=paper_parameters(model_path),
        diagnostics_period_s=0.0,
    )
    wrinkle = WrinkleNode(context=ctx, diagnostics_period_s=0.0)
    sender = rclpy.create_node("test_sender", context=ctx)
    pub = sender.create_publisher(PointCloud2, "/camera/depth_registered/points", PUBLISHER_QOS)
    probe = Probe(
        ctx, {"/clothgrasp/keypart/mask": Image, "/clothgrasp/wrinkles/candidates": PointCloud2}
    )
    ex = SingleThreadedExecutor(context=ctx)
    for n in (keypart, wrinkle, sender, probe.node):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 2, 10)
        _, bad = _bad_clouds()
        for i, msg in enumerate(bad):
            msg.header = _header(10 + i)
            pub.publish(msg)
            assert spin_until(
                ex,
                lambda: keypart.stats.frames_dropped == wrinkle.stats.frames_dropped == i + 1,
                10,
            )
        assert "bad PointCloud2" in keypart.stats.last_drop_reason
        assert keypart.stats.frames_out == wrinkle.stats.frames_out == 0
        # a real frame (from the synthetic set) right after: processed by both
        cloud = read_pcd(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[0])
        pub.publish(msg_adapters.to_pointcloud2(cloud, _header(20)))
        got = probe.got
        assert spin_until(
            ex,
            lambda: got["/clothgrasp/keypart/mask"] and got["/clothgrasp/wrinkles/candidates"],
            30,
        )
        assert stamp_of(got["/clothgrasp/keypart/mask"][0]) == (20, 0)
        assert keypart.stats.frames_out == wrinkle.stats.frames_out == 1
        assert keypart.last_result.label is not None and len(wrinkle.last_result.rc) > 0
        # an unusable but well-formed cloud (4 x 5 points): no detection, still answered
        pub.publish(_bad_clouds()[0])
        assert spin_until(
            ex,
            lambda: (
                len(got["/clothgrasp/keypart/mask"]) == 2
                and len(got["/clothgrasp/wrinkles/candidates"]) == 2
            ),
            10,
        )
        assert not msg_adapters.image_to_array(got["/clothgrasp/keypart/mask"][1]).any()
        assert got["/clothgrasp/wrinkles/candidates"][1].width == 0
        status = {kv.key: kv.value for kv in keypart.diagnostic_status().values}
        assert (
            status["frames_in"] == "5"
            and status["frames_out"] == "2"
            and status["frames_dropped"] == "3"
        )
        assert float(status["processing_ms_mean"]) > 0
    finally:
        ex.shutdown()
        for n in (keypart, wrinkle, sender, probe.node):
            n.destroy_node()


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _mask_msg(mask, sec):
    return msg_adapters.array_to_image(np.asarray(mask, np.uint8), "mono8", _header(sec))


def _neck_scene():
    """A 60 x 80 mask with a neck (code 1) and 4 wrinkle candidates, 2 of them in the ring."""
    mask = np.zeros((60, 80), np.uint8)
    mask[20:30, 30:50] = L.LABEL_CODES[L.NECK_SHIRT]
    rc = np.array([[25, 24], [25, 56], [5, 5], [55, 75]])
    scores = np.array([1.0, 0.9, 0.5, 0.4], np.float32)
    xyz = np.array(
        [[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.2, 0.1, 1.1], [0.3, 0.2, 1.2]], np.float32
    )
    normals = np.array(
        [[0.0, 0.0, -1.0], [0.0, 0.6, -0.8], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0]], np.float32
    )
    return mask, rc, scores, xyz, normals


def _cand_msg(rc, scores, xyz, normals, sec):
    from clothgrasp_ros.perception.results import WrinkleResult

    res = WrinkleResult(
        vesselness=None, rc=rc, scores=scores, xyz=xyz, normals=normals, roughness={}
    )
    return candidates_message(_header(sec), res)


def test_grasp_node_pairs_by_stamp_and_selects_like_the_pipeline(ctx):
    clock = FakeClock()
    node = GraspNode(
        context=ctx,
        clock=clock,
        diagnostics_period_s=0.0,
        parameter_overrides=[Parameter("ring_px", value=10)],
    )
    out = []
    node._pub_poses.publish = out.append
    markers = []
    node._pub_markers.publish = markers.append
    try:
        mask, rc, scores, xyz, normals = _neck_scene()
        want = select_grasps(mask, rc, scores, xyz, normals, ring_px=10)
        assert len(want.rc) == 2
        node.guarded("mask", node.on_mask, _mask_msg(mask, 5))
        node.guarded(
            "cand", node.on_candidates, _cand_msg(rc, scores, xyz, normals, 6)
        )  # another stamp
        assert out == [] and len(node._cache) == 2
        node.guarded("cand", node.on_candidates, _cand_msg(rc, scores, xyz, normals, 5))
        assert len(out) == 1 and stamp_of(out[0]) == (5, 0) and out[0].header.frame_id == FRAME
        pos = np.array([[p.position.x, p.position.y, p.position.z] for p in out[0].poses])
        np.testing.assert_array_equal(pos, want.xyz.astype(np.float64))
        quat = np.array(
            [
                [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                for p in out[0].poses
            ]
        )
        np.testing.assert_allclose(quat, grasp_orientations(want.normals), atol=1e-12)
        assert [m.ns for m in markers[0].markers] == [
            "",
            "grasp_points",
            "approach",
            "grasp_points",
            "approach",
            "label",
        ]
        # the contour of frame 5 comes late: the markers are sent again with it
        contour = msg_adapters.make_polygon_stamped(
            _header(5), [[0, 0, 1], [0.1, 0, 1], [0.1, 0.1, 1]]
        )
        node.guarded("contour", node.on_contour, contour)
        assert len(markers) == 2 and "keypart_contour" in [m.ns for m in markers[1].markers]
        strip = next(m for m in markers[1].markers if m.ns == "keypart_contour")
        assert len(strip.points) == 4  # closed
        # a duplicate / late half of a published frame: ignored and counted
        node.guarded("mask", node.on_mask, _mask_msg(mask, 5))
        assert len(out) == 1 and node.counts["late_inputs"] == 1
        # frame 6 never gets its mask: dropped after pair_timeout_s, its late mask ignored
        clock.t += 2.5
        assert node.expire() == 1 and node.counts["pairs_expired"] == 1 and len(node._cache) == 0
        node.guarded("mask", node.on_mask, _mask_msg(mask, 6))
        assert len(out) == 1 and node.counts["late_inputs"] == 2
        # a mask with no key part: an empty PoseArray, markers only DELETEALL
        node.guarded("mask", node.on_mask, _mask_msg(np.zeros_like(mask), 7))
        node.guarded("cand", node.on_candidates, _cand_msg(rc, scores, xyz, normals, 7))
        assert (
            len(out) == 2
            and out[1].poses == []
            and [m.action for m in markers[-1].markers] == [Marker.DELETEALL]
        )
        # the cache is bounded: the oldest unpaired frame goes first
        node.set_parameters([Parameter("cache_size", value=2)])
        for sec in (10, 11, 12):
            node.guarded("mask", node.on_mask, _mask_msg(mask, sec))
        assert node.counts["pairs_evicted"] == 1 and [k[0] for k in node._cache] == [11, 12]
        assert node.stats.frames_dropped == 2 and node.stats.frames_out == 2
        status = {kv.key: kv.value for kv in node.diagnostic_status().values}
        assert (
            status["pairs_expired"] == "1"
            and status["pairs_evicted"] == "1"
            and status["late_inputs"] == "2"
        )
    finally:
        node.destroy_node()


def test_grasp_node_bad_inputs_dropped_then_next_pair_processed(ctx):
    node = GraspNode(context=ctx, clock=FakeClock(), diagnostics_period_s=0.0)
    out = []
    node._pub_poses.publish = out.append
    node._pub_markers.publish = lambda m: None
    try:
        mask, rc, scores, xyz, normals = _neck_scene()
        rgb = msg_adapters.array_to_image(np.zeros((60, 80, 3), np.uint8), "rgb8", _header(1))
        not_codes = _mask_msg(np.full((60, 80), 7), 1)
        short = _mask_msg(mask, 1)
        short.data = short.data[:-1]
        no_score = msg_adapters.make_pointcloud2(
            _header(1), {k: np.zeros(3, np.float32) for k in CANDIDATE_FIELDS[:-1]}
        )
        nan = _cand_msg(rc, scores, np.full_like(xyz, np.nan), normals, 2)
        outside = _cand_msg(rc + 100, scores, xyz, normals, 3)
        for m in (rgb, not_codes, short):
            assert not node.guarded("mask", node.on_mask, m)
        assert not node.guarded("cand", node.on_candidates, no_score)
        node.guarded("mask", node.on_mask, _mask_msg(mask, 2))
        assert not node.guarded("cand", node.on_candidates, nan)
        node.guarded("mask", node.on_mask, _mask_msg(mask, 3))
        assert not node.guarded("cand", node.on_candidates, outside)
        assert out == [] and node.stats.frames_dropped == 6
        assert "pixels outside the 80 x 60 mask" in node.stats.last_drop_reason
        node.guarded("mask", node.on_mask, _mask_msg(mask, 4))
        assert node.guarded("cand", node.on_candidates, _cand_msg(rc, scores, xyz, normals, 4))
        assert len(out) == 1 and len(out[0].poses) == 2
    finally:
        node.destroy_node()


def test_decode_candidates_round_trip():
    mask, rc, scores, xyz, normals = _neck_scene()
    d = decode_candidates(_cand_msg(rc, scores, xyz, normals, 1), mask.shape)
    np.testing.assert_array_equal(d["rc"], rc)
    np.testing.assert_array_equal(d["xyz"], xyz)
    np.testing.assert_array_equal(d["normals"], normals)
    np.testing.assert_array_equal(d["scores"], scores)
    empty = decode_candidates(
        _cand_msg(
            np.zeros((0, 2), int),
            np.zeros(0, np.float32),
            np.zeros((0, 3), np.float32),
            np.zeros((0, 3), np.float32),
            1,
        ),
        mask.shape,
    )
    assert empty["rc"].shape == (0, 2)


def test_contour_points_3d_robust_to_nan():
    xyz = np.arange(5 * 6 * 3, dtype=np.float32).reshape(5, 6, 3)
    xyz[2, 3] = np.nan
    xyz[0:2, 0:2] = np.nan
    pts = contour_points_3d([[2, 3], [0.4, 0.2], [4, 5], [9, 9]], xyz, window=1)
    # (2, 3): median of its 8 valid neighbours; (0, 0): no valid point within 1 -> left out;
    # (9, 9) clipped to (4, 5)
    neigh = xyz[1:4, 2:5].reshape(-1, 3)
    neigh = neigh[np.isfinite(neigh).all(1)]
    np.testing.assert_array_equal(
        pts, np.stack([np.median(neigh, 0), xyz[4, 5], xyz[4, 5]]).astype(np.float64)
    )


def test_grasp_markers_no_detection():
    ma = grasp_markers(
        _header(),
        None,
        GraspResult(rc=np.zeros((0, 2), int), xyz=np.zeros((0, 3)), normals=np.zeros((0, 3))),
    )
    assert [m.action for m in ma.markers] == [Marker.DELETEALL]


def test_detector_specs_match_config():
    for f in dataclasses.fields(GraspDetectorConfig):
        (spec,) = [s for s in P.detector_specs() if s.name == f.name]
        default = GraspDetectorConfig().to_dict()[f.name]
        assert spec.default == default and f.metadata["description"] in spec.description
        if f.metadata.get("low") is not None and not isinstance(default, list):
            assert spec.range == (f.metadata["low"], f.metadata["high"])
    staged = [n for st in P.NODE_STAGES.values() for n in P.detector_field_names(st)]
    assert sorted(set(staged)) == sorted(
        P.detector_field_names()
    )  # every field belongs to some node


def test_max_rate_picks_frames_by_stamp(ctx, model_path):
    """max_rate_hz: the first frame of each 1/rate slot, the same choice in every node."""
    keypart = KeypartNode(
        context=ctx,
        diagnostics_period_s=0.0,
        parameter_overrides=[
            *paper_parameters(model_path),
            Parameter("max_rate_hz", value=4.0),
        ],
        subscribe=False,
    )
    wrinkle = WrinkleNode(
        context=ctx,
        diagnostics_period_s=0.0,
        parameter_overrides=[Parameter("max_rate_hz", value=4.0)],
        subscribe=False,
    )
    try:
        stamps = [
            (10, 0),
            (10, 100_000_000),
            (10, 260_000_000),
            (10, 300_000_000),
            (10, 740_000_000),
            (11, 10_000_000),
            (9, 0),
        ]  # the last goes back in time (a replay restarting)
        want = [True, False, True, False, True, True, True]
        assert [keypart.frame_due(_header(*s)) for s in stamps] == want
        # wrinkle_node missed the second frame (busy): it still makes keypart_node's choices
        assert [wrinkle.frame_due(_header(*stamps[i])) for i in (0, 2, 3, 4)] == [
            True,
            True,
            False,
            True,
        ]
        assert keypart.frames_skipped == 2
        assert {kv.key: kv.value for kv in keypart.diagnostic_status().values}[
            "frames_skipped"
        ] == "2"
        # skipped frames publish nothing and are not counted as received
        sent = []
        keypart._pub_mask.publish = sent.append
        keypart.process(
            msg_adapters.to_pointcloud2(
                OrganizedCloud(xyz=np.ones((4, 5, 3), np.float32)), _header(9, 100_000_000)
            )
        )  # slot of (9, 0)
        assert sent == [] and keypart.stats.frames_in == 0
        (ok,) = keypart.set_parameters([Parameter("max_rate_hz", value=0.0)])
        assert ok.successful and keypart.frame_due(_header(9, 100_000_000))
    finally:
        keypart.destroy_node()
        wrinkle.destroy_node()


def test_topic_remapping(model_path):
    """--ros-args -r moves the camera input and the outputs; -r __ns puts a node in a namespace."""
    context = rclpy.Context()
    rclpy.init(
        context=context,
        args=[
            "--ros-args",
            "-r",
            "/camera/depth_registered/points:=/head/points",
            "-r",
            "clothgrasp/grasp_points:=/robot/grasps",
        ],
    )
    nodes = make_graph(
        context,
        with_replay=False,
        shared_input=False,
        diagnostics_period_s=0.0,
        overrides={"keypart_node": paper_parameters(model_path)},
    )
    ns = GraspNode(context=context, namespace="/perception", diagnostics_period_s=0.0)
    try:
        keypart, wrinkle, grasp = nodes
        assert keypart._sub.topic_name == wrinkle._sub.topic_name == "/head/points"
        assert grasp._pub_poses.topic_name == "/robot/grasps"
        assert keypart._pub_mask.topic_name == "/clothgrasp/keypart/mask"
        assert ns._pub_markers.topic_name == "/perception/clothgrasp/markers"
    finally:
        for n in nodes + [ns]:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def _mutations(msg, rng, n):
    """``n`` seeded mutations of a PointCloud2 / Image: fields, sizes, steps, data length, values."""
    import array
    import copy

    out = []
    for _ in range(n):
        m = copy.deepcopy(msg)
        for _ in range(int(rng.integers(1, 3))):
            kind = int(rng.integers(0, 8))
            if kind == 0:
                m.data = array.array("B", bytes(m.data)[: int(rng.integers(0, len(m.data) + 1))])
            elif kind == 1:
                m.data = array.array("B", bytes(m.data) + bytes(int(rng.integers(1, 64))))
            elif kind == 2:
                m.height = int(rng.choice([0, 1, m.height + 1, 2**31 - 1]))
            elif kind == 3:
                m.width = int(rng.choice([0, 1, m.width - 1, 2**31 - 1]))
            elif kind == 4 and isinstance(m, PointCloud2) and m.fields:
                f = m.fields[int(rng.integers(0, len(m.fields)))]
                attr = ["name", "offset", "datatype", "count"][int(rng.integers(0, 4))]
                setattr(
                    f,
                    attr,
                    {
                        "name": "q",
                        "offset": int(rng.integers(0, 64)),
                        "datatype": int(rng.integers(0, 12)),
                        "count": int(rng.integers(0, 4)),
                    }[attr],
                )
            elif kind == 5:
                if isinstance(m, PointCloud2):
                    m.point_step = int(rng.integers(0, 40))
                else:
                    m.step = int(rng.integers(0, 200))
            elif kind == 6:
                if isinstance(m, PointCloud2):
                    m.row_step = int(rng.integers(0, 2000))
                else:
                    m.encoding = str(rng.choice(["rgb8", "16UC1", "bogus", "32FC1"]))
            else:  # NaN / Inf / huge values in the payload
                raw = np.frombuffer(bytes(m.data), np.uint8).copy()
                if raw.size >= 4:
                    idx = rng.integers(0, raw.size // 4, size=max(1, raw.size // 40)) * 4
                    for i in idx:
                        raw[i : i + 4] = np.frombuffer(
                            np.float32(rng.choice([np.nan, np.inf, -np.inf, 3e38])).tobytes(),
                            np.uint8,
                        )
                m.data = array.array("B", raw.tobytes())
        out.append(m)
    return out


def test_fuzzed_messages_never_escape_and_the_next_frame_is_processed(ctx, model_path, synth_dir):
    """150 mutated messages into each node's callbacks (seeded): each is processed or dropped
    (counted, logged) as a bad message, and a real frame afterwards is processed.

    The cloud is 40 x 48 random points, large enough that the mutants which still
    decode run the perception stages (with NaN / Inf values among them).
    """
    rng = np.random.default_rng(8)
    keypart = KeypartNode(
        context=ctx,
        parameter_overrides=paper_parameters(model_path),
        diagnostics_period_s=0.0,
        subscribe=False,
    )
    wrinkle = WrinkleNode(context=ctx, diagnostics_period_s=0.0, subscribe=False)
    grasp = GraspNode(context=ctx, clock=FakeClock(), diagnostics_period_s=0.0)
    try:
        cloud = msg_adapters.to_pointcloud2(
            OrganizedCloud(
                xyz=rng.uniform(0.5, 1.5, (40, 48, 3)).astype(np.float32),
                rgb=np.zeros((40, 48, 3), np.uint8),
            ),
            _header(1),
        )
        mask, rc, scores, xyz, normals = _neck_scene()
        for node, cb, msg in (
            (keypart, keypart.process, cloud),
            (wrinkle, wrinkle.process, cloud),
            (grasp, grasp.on_mask, _mask_msg(mask, 1)),
            (grasp, grasp.on_candidates, _cand_msg(rc, scores, xyz, normals, 1)),
        ):
            for i, m in enumerate(_mutations(msg, rng, 150)):
                m.header = _header(1000 + i)
                node.guarded("fuzz", cb, m)  # raises nothing, whatever the message
        assert keypart.stats.frames_dropped > 50 and wrinkle.stats.frames_dropped > 50
        # every drop is a bad message (ValueError / TypeError of the adapters),
        # not a perception failure
        for node in (keypart, wrinkle, grasp):
            assert not [k for k in node._warned if ":failed:" in k], sorted(node._warned)
        assert keypart.stats.frames_in == keypart.stats.frames_out + keypart.stats.frames_dropped
        good = msg_adapters.to_pointcloud2(
            read_pcd(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[0]), _header(5000)
        )
        out_k, out_w = keypart.stats.frames_out, wrinkle.stats.frames_out
        assert (
            keypart.guarded("PointCloud2", keypart.process, good)
            and keypart.stats.frames_out == out_k + 1
        )
        assert (
            wrinkle.guarded("PointCloud2", wrinkle.process, good)
            and wrinkle.stats.frames_out == out_w + 1
        )
        assert keypart.last_result.label is not None
        sent = []
        grasp._pub_poses.publish = sent.append
        grasp.guarded("mask", grasp.on_mask, _mask_msg(mask, 5000))
        grasp.guarded("cand", grasp.on_candidates, _cand_msg(rc, scores, xyz, normals, 5000))
        assert not sent  # keypart_node publishes the garment mask: the frame waits for it
        garment = np.full(np.shape(mask), 255, np.uint8)
        grasp.guarded("garment", grasp.on_garment, _mask_msg(garment, 5000))
        assert len(sent) == 1 and len(sent[0].poses) == 2
    finally:
        for n in (keypart, wrinkle, grasp):
            n.destroy_node()


def test_grasp_node_keeps_the_points_on_the_garment_mask(ctx):
    """With a clothgrasp/garment/mask of the frame, grasp_node selects as detect does with the
    garment outline: candidates off it are never chosen (the paper's rule, which chooses
    among them); a bad garment message is dropped."""
    node = GraspNode(
        context=ctx,
        clock=FakeClock(),
        diagnostics_period_s=0.0,
        parameter_overrides=[
            Parameter("ring_px", value=10),
            Parameter("grasp_margin_px", value=0),
            Parameter("grasp_method", value="paper"),
        ],
    )
    out = []
    node._pub_poses.publish = out.append
    try:
        mask, rc, scores, xyz, normals = _neck_scene()
        # one more candidate below the neck, on the garment
        rc = np.vstack([rc, [[36, 40]]])
        scores = np.append(scores, np.float32(0.8))
        xyz = np.vstack([xyz, [[0.05, 0.05, 1.0]]]).astype(np.float32)
        normals = np.vstack([normals, [[0.0, 0.0, -1.0]]]).astype(np.float32)
        free = select_grasps(mask, rc, scores, xyz, normals, ring_px=10, method="paper")
        garment = np.zeros(mask.shape, bool)
        garment[:, 28:] = True  # the candidate at column 24 is off the garment
        assert any(c < 28 for _, c in free.rc)
        want = select_grasps(
            mask, rc, scores, xyz, normals, ring_px=10, method="paper", allowed=garment
        )
        node.guarded("garment", node.on_garment, _mask_msg(garment.astype(np.uint8) * 255, 7))
        node.guarded("mask", node.on_mask, _mask_msg(mask, 7))
        node.guarded("cand", node.on_candidates, _cand_msg(rc, scores, xyz, normals, 7))
        assert len(out) == 1
        pos = np.array([[p.position.x, p.position.y, p.position.z] for p in out[0].poses])
        np.testing.assert_array_equal(pos, want.xyz.astype(np.float64).reshape(-1, 3))
        assert len(want.rc) == 2 and all(garment[r, c] for r, c in want.rc)
        bad = _mask_msg(np.full(mask.shape, 7, np.uint8), 8)
        assert node.guarded("garment", node.on_garment, bad) is False
        assert node.counts["garments_in"] == 2
    finally:
        node.destroy_node()
