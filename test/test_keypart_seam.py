"""The key-part detector seam: a second detector runs through detect, the node graph and evaluate.

``oracle_detector.OracleDetector`` (test/oracle_detector.py) answers the
labelled key part of the samples its model knows; nothing of the package is
changed for it: the config names it (``package.module:Class``) or
``register`` gives it a name.
"""

import dataclasses
import json
import os

import numpy as np
import pytest
from oracle_detector import OracleDetector, write_oracle_model
from ros_helpers import ctx  # noqa: F401  (fixture)

from clothgrasp_ros import cli
from clothgrasp_ros.io.dataset import iter_dataset
from clothgrasp_ros.perception import labels as L
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart import detector as seam
from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.generator import generate_dataset

SPEC = "oracle_detector:OracleDetector"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Six synthetic scenes (seed 11): shirts, t-shirts, pants, one textile, one hidden key part."""
    out = tmp_path_factory.mktemp("oracle")
    generate_dataset(str(out), count=6, seed=11, textiles=0.2, hidden=0.2)
    model = write_oracle_model(out, tmp_path_factory.mktemp("oracle_model") / "oracle.json")
    return out, model


def _visible(meta):
    kp = meta.get("keypart") or {}
    return (
        kp.get("label")
        if kp.get("label") in L.KEYPART_LABELS and kp.get("visible", True)
        else None
    )


# -------------------------------------------------------------------- the registry
def test_net_is_the_default_and_paper_is_registered():
    from clothgrasp_ros.perception.keypart.net import NetDetector

    assert GraspDetectorConfig().keypart_detector == "net"
    assert isinstance(GraspDetector().keypart_detector, NetDetector)
    assert seam.detector_class("paper") is PaperDetector
    paper = GraspDetector(GraspDetectorConfig(keypart_detector="paper"))
    assert isinstance(paper.keypart_detector, seam.KeypartDetector)
    assert seam.detector_trainer("paper").__name__ == "train_detector_model"


def test_bad_names_are_refused_naming_the_parameter():
    with pytest.raises(ValueError, match="keypart_detector"):
        GraspDetectorConfig(keypart_detector="Not a name")
    with pytest.raises(
        ValueError, match=r"keypart_detector 'nosuch': no such detector \(known: .*paper"
    ):
        seam.load_detector(GraspDetectorConfig(keypart_detector="nosuch"))
    with pytest.raises(ValueError, match="cannot import"):
        seam.load_detector(GraspDetectorConfig(keypart_detector="no_such_module:Detector"))
    with pytest.raises(ValueError, match="not a detector class"):
        seam.detector_class("json:JSONDecoder")
    with pytest.raises(ValueError, match="detector name"):
        seam.register("Bad Name")
    with pytest.raises(ValueError, match="registered already"):
        seam.register("paper")(OracleDetector)


def test_register_gives_a_detector_a_name(dataset):
    _, model = dataset
    seam.register("test_oracle")(OracleDetector)
    try:
        assert seam.detector_class("test_oracle") is OracleDetector
        det = seam.load_detector(GraspDetectorConfig(keypart_detector="test_oracle"), model)
        assert isinstance(det, OracleDetector) and isinstance(det, seam.KeypartDetector)
        with pytest.raises(ValueError, match="no trainer"):
            seam.register("test_untrainable")(type("Untrainable", (PaperDetector,), {}))
            seam.detector_trainer("test_untrainable")
    finally:
        seam._REGISTRY.pop("test_oracle", None)
        seam._REGISTRY.pop("test_untrainable", None)
        OracleDetector.name = "oracle"


def test_a_bad_model_is_refused_by_the_loader(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=r"bad\.json: not an oracle model"):
        seam.load_detector(GraspDetectorConfig(keypart_detector=SPEC), str(bad))
    with pytest.raises(ValueError, match="no bundled model"):
        GraspDetector(GraspDetectorConfig(keypart_detector=SPEC)).keypart_detector


# -------------------------------------------------------------------- detect
def test_second_detector_through_detect(dataset):
    data, model = dataset
    det = GraspDetector(GraspDetectorConfig(keypart_detector=SPEC), model=model)
    seen = set()
    for s in iter_dataset(data):
        want = _visible(s.meta)
        got = det.detect(s.cloud)
        assert got.label == want, s.name
        seen.add(want)
        if want is not None:
            assert got.keypart.mask.any() and len(got.contour_uv) >= 3
            assert len(got.grasp_uv) == 2
            u, v = got.grasp_uv.T
            assert got.garment[v, u].all()  # grasp selection kept them on the garment
            assert json.loads(json.dumps(got.to_json_dict()))["label"] == want
        else:
            assert got.reason == "no key part recognised"
    assert None in seen and len(seen - {None}) >= 2  # rejections and key parts both tested


# -------------------------------------------------------------------- evaluate
def test_second_detector_through_evaluate(dataset, tmp_path, capsys):
    data, model = dataset
    out = tmp_path / "eval.json"
    argv = ["evaluate", "--dataset", str(data), "--model", model, "--quiet"]
    argv += ["-p", f"keypart_detector:={SPEC}", "--json", str(out)]
    assert cli.main(argv) == 0
    res = json.loads(out.read_text())
    table1 = res["table1"]
    for row in ("NS", "NTS", "W"):
        if row in table1 and sum(table1[row].values()):
            assert table1[row][row] == pytest.approx(100.0), (row, table1[row])
    assert table1["none"]["ND"] == pytest.approx(100.0)


def test_second_detector_is_trained_through_the_seam(dataset, tmp_path, capsys):
    data, _ = dataset
    out = tmp_path / "oracle_trained.json"
    argv = ["train", "--dataset", str(data), "--detector", SPEC, "--out", str(out), "--quiet"]
    assert cli.main(argv) == 0
    assert "oracle: 6 frames" in capsys.readouterr().out
    table = json.loads(out.read_text())
    assert len(table) == 6
    assert cli.main(argv + ["--max-negatives", "2"]) == 2
    assert "takes no --max-negatives" in capsys.readouterr().err


# -------------------------------------------------------------------- node graph
@pytest.mark.ros
def test_second_detector_through_the_node_graph(dataset, ctx):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from ros_helpers import spin_until
    from sensor_msgs.msg import Image

    import msg_adapters
    from clothgrasp_ros.nodes.bringup import make_graph

    data, model = dataset
    sample = next(s for s in iter_dataset(data) if _visible(s.meta))
    frame_id = f"seam_{os.getpid()}"
    nodes = make_graph(
        ctx,
        with_replay=True,
        overrides={
            "replay_node": [
                Parameter("path", value=str(sample.pcd_path)),
                Parameter("rate_hz", value=1.0),
                Parameter("frame_id", value=frame_id),
            ],
            "keypart_node": [
                Parameter("keypart_detector", value=SPEC),
                Parameter("model_path", value=model),
            ],
        },
        diagnostics_period_s=0.0,
    )
    probe = rclpy.create_node("seam_probe", context=ctx)
    masks = []
    probe.create_subscription(
        Image,
        "/clothgrasp/keypart/mask",
        lambda m: masks.append(m) if m.header.frame_id == frame_id else None,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
    )
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes + [probe]:
        ex.add_node(n)
    try:
        assert isinstance(nodes[1].detector.keypart_detector, OracleDetector)
        assert spin_until(ex, lambda: masks, timeout=60)
        mask = msg_adapters.image_to_array(masks[0])
        want = GraspDetector(dataclasses.replace(nodes[1].config), model=model).detect(
            sample.cloud
        )
        codes = set(np.unique(mask)) - {0}
        assert codes == {L.LABEL_CODES[_visible(sample.meta)]}
        np.testing.assert_array_equal(mask, want.keypart.label_mask)
        # a bad detector name at run time is refused, the oracle kept
        (res,) = nodes[1].set_parameters([Parameter("keypart_detector", value="nosuch")])
        assert not res.successful and "nosuch" in res.reason
        assert isinstance(nodes[1].detector.keypart_detector, OracleDetector)
        # a detector that needs no model replaces it, without the oracle's table
        (res,) = nodes[1].set_parameters(
            [Parameter("keypart_detector", value="oracle_detector:NothingDetector")]
        )
        assert res.successful
        assert type(nodes[1].detector.keypart_detector).__name__ == "NothingDetector"
        assert nodes[1].detector.model is None
    finally:
        ex.shutdown()
        for n in nodes + [probe]:
            n.destroy_node()


def test_pipeline_keeps_its_former_bundled_model_path_with_a_warning():
    from clothgrasp_ros.perception import pipeline
    from clothgrasp_ros.perception.keypart.paper.model import bundled_model_path

    with pytest.warns(DeprecationWarning, match="keypart.paper.model.bundled_model_path"):
        old = pipeline.bundled_model_path
    assert old is bundled_model_path
    with pytest.raises(AttributeError, match="no_such_name"):
        pipeline.no_such_name  # noqa: B018
