"""The net's garment head: the whole garment's class beside the per-pixel classes.

The reading rule (:func:`garment_answer`) on hand-built answers; the export,
the model file and a tiny training with torch (the ``learn`` extra, skipped
without it).
"""

import json

import cv2
import numpy as np
import pytest

from clothgrasp_ros.io.dataset import load_sample
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart import detector as seam
from clothgrasp_ros.perception.keypart.net.cache import garment_code
from clothgrasp_ros.perception.keypart.net.channels import CHANNELS, CLASSES, GARMENTS
from clothgrasp_ros.perception.keypart.net.detector import (
    best_region,
    garment_answer,
    head_fallback,
    min_region_px,
)
from clothgrasp_ros.perception.keypart.net.model import (
    META_KEY,
    NetModel,
    append_metadata,
    read_metadata,
)
from clothgrasp_ros.synth.generator import generate_dataset

REGION = np.ones((3, 4), bool)


def _g(none, shirt, tshirt, pants):
    return np.array([none, shirt, tshirt, pants], np.float32)


# -------------------------------------------------------------------- the reading rule
def test_the_garment_names_the_key_part():
    found = ("waist", REGION, 0.9)
    label, region, conf = garment_answer(found, _g(0.1, 0.6, 0.2, 0.1), "label")
    assert (label, conf) == ("neck_shirt", 0.9) and region is REGION
    assert garment_answer(found, _g(0.0, 0.1, 0.7, 0.2), "both")[0] == "neck_tshirt"
    assert garment_answer(("neck_shirt", REGION, 0.8), _g(0, 0.2, 0.1, 0.7), "both")[0] == "waist"
    # a textile the most probable of all: label alone still names the likeliest garment
    assert garment_answer(found, _g(0.5, 0.1, 0.3, 0.1), "label")[0] == "neck_tshirt"


def test_a_textile_rejects_only_where_asked():
    found = ("neck_tshirt", REGION, 0.7)
    textile = _g(0.4, 0.3, 0.2, 0.1)
    assert garment_answer(found, textile, "reject") is None
    assert garment_answer(found, textile, "both") is None
    assert garment_answer(found, textile, "regions") == found
    # reject alone keeps the region's own label when a garment is the most probable
    assert garment_answer(found, _g(0.2, 0.5, 0.2, 0.1), "reject") == found


def test_no_region_or_no_head_is_the_regions_answer():
    assert garment_answer(None, _g(0, 1, 0, 0), "both") is None
    found = ("waist", REGION, 0.6)
    assert garment_answer(found, None, "both") == found


def _doubted():
    """(5, 20, 20) probabilities: a neck_tshirt region of 30 px at 0.5 and a waist region of
    40 px at 0.55, both under the detector's 0.6, on a garment."""
    p = np.zeros((len(CLASSES), 20, 20), np.float32)
    p[CLASSES.index("garment")] = 1.0
    for k, conf, rows in (("neck_tshirt", 0.5, slice(2, 5)), ("waist", 0.55, slice(12, 16))):
        p[:, rows, 5:15] = 0.0
        p[CLASSES.index(k), rows, 5:15] = conf
        p[CLASSES.index("garment"), rows, 5:15] = 0.9 - conf
        p[CLASSES.index("table"), rows, 5:15] = 0.1
    return p


def test_the_fallback_takes_the_sure_garments_key_part_from_a_weaker_region():
    p = _doubted()
    assert best_region(p, 0.6, 10, merge=True) is None  # what the detector keeps first
    label, region, conf = head_fallback(p, _g(0.1, 0.1, 0.75, 0.05), 0.7, 0.4, 10, merge=True)
    # the t-shirt's neck, though the waist region is the more confident of the two
    assert (label, int(region.sum()), round(conf, 6)) == ("neck_tshirt", 30, 0.5)
    label, region, _ = head_fallback(p, _g(0.1, 0.05, 0.1, 0.75), 0.7, 0.4, 10, merge=True)
    assert (label, int(region.sum())) == ("waist", 40)
    assert (
        head_fallback(p, _g(0.1, 0.8, 0.05, 0.05), 0.7, 0.4, 10, merge=True) is None
    )  # no neck_shirt
    assert head_fallback(p, _g(0.1, 0.1, 0.65, 0.15), 0.7, 0.4, 10, merge=True) is None  # unsure
    assert head_fallback(p, _g(0.8, 0.0, 0.2, 0.0), 0.7, 0.4, 10, merge=True) is None  # a textile
    assert head_fallback(p, _g(0.1, 0.1, 0.75, 0.05), 0.7, 0.55, 10, merge=True) is None
    assert head_fallback(p, _g(0.1, 0.1, 0.75, 0.05), 0.7, 0.4, 31, merge=True) is None
    assert head_fallback(p, _g(0.1, 0.1, 0.75, 0.05), 0.0, 0.4, 10, merge=True) is None  # off
    assert head_fallback(p, None, 0.7, 0.4, 10, merge=True) is None  # a net without the head
    sure = _g(0.1, 0.1, 0.75, 0.05)
    assert head_fallback(p, sure, 0.7, 0.4, 10, merge=True, use="regions") is None
    # per class (net_region: class) alike
    assert head_fallback(p, sure, 0.7, 0.4, 10)[0] == "neck_tshirt"


def test_best_region_of_one_label():
    p = _doubted()
    assert best_region(p, 0.4, 10, merge=True)[0] == "waist"
    assert best_region(p, 0.4, 10, merge=True, only="neck_tshirt")[0] == "neck_tshirt"
    assert best_region(p, 0.4, 10, only="neck_tshirt")[0] == "neck_tshirt"
    assert best_region(p, 0.4, 10, merge=True, only="neck_shirt") is None


def test_the_fallbacks_parameters():
    c = GraspDetectorConfig()
    assert (c.net_fallback_garment, c.net_fallback_min_confidence) == (0.7, 0.4)
    assert c.net_fallback_min_area_px == 1500
    with pytest.raises(ValueError, match="net_fallback_garment"):
        GraspDetectorConfig(net_fallback_garment=1.5)


def test_a_samples_garment_code():
    assert [garment_code({"class": g}) for g in GARMENTS] == [0, 1, 2, 3]
    assert garment_code({"class": "robe"}) == -1
    assert garment_code({}) == -1


def test_the_parameter_takes_only_its_choices():
    assert GraspDetectorConfig().net_garment_head == "reject"
    with pytest.raises(ValueError, match="net_garment_head"):
        GraspDetectorConfig(net_garment_head="always")


# -------------------------------------------------------------------- export, file, training
def test_a_net_with_the_head_exports_and_reads_as_torch_runs_it():
    torch = pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.unet import (
        build_unet,
        export_onnx,
        load_onnx_weights,
    )

    torch.manual_seed(5)
    net = build_unet(len(CHANNELS), len(CLASSES), garment_head=len(GARMENTS)).eval()
    with torch.no_grad():  # normalisations of a trained net (untrained, equal folded
        for m in net.modules():  # biases are one shared initializer in the export)
            if isinstance(m, torch.nn.BatchNorm2d):
                m.bias.uniform_(-0.5, 0.5)
                m.running_mean.uniform_(-0.5, 0.5)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(1, len(CHANNELS), 120, 160)).astype(np.float32)
    with torch.no_grad():
        want_s, want_g = (t.numpy() for t in net(torch.from_numpy(x)))
    data = export_onnx(net, len(CHANNELS), (160, 120))
    meta = {
        "format": "clothgrasp-keypart-net", "version": 1, "channels": list(CHANNELS),
        "classes": list(CLASSES), "garments": list(GARMENTS), "resolution": [160, 120],
        "mean": [0.0] * len(CHANNELS), "std": [1.0] * len(CHANNELS),
    }  # fmt: skip
    model = NetModel(append_metadata(data, META_KEY, json.dumps(meta)), "head.onnx")
    assert model.garments == GARMENTS
    scores, garment = model.forward_all(x)
    np.testing.assert_allclose(scores, want_s, atol=1e-4)
    np.testing.assert_allclose(garment, want_g, atol=1e-4)
    prob, gprob = model.outputs(x[0])
    np.testing.assert_allclose(gprob.sum(), 1.0, atol=1e-6)
    np.testing.assert_allclose(gprob, torch.softmax(torch.from_numpy(want_g), 1)[0], atol=1e-5)
    # a wider input (a 16:9 frame's) still gives one garment answer
    model.net.setInput(rng.normal(size=(1, len(CHANNELS), 120, 216)).astype(np.float32))
    assert model.net.forward(["scores", "garment"])[1].shape == (1, len(GARMENTS))
    ort = pytest.importorskip("onnxruntime")
    sess = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(sess.run(["garment"], {"channels": x})[0], garment, atol=1e-4)
    # the weights read back (for a fine-tuning) give the same net; a net without the
    # head refuses them
    again = build_unet(len(CHANNELS), len(CLASSES), garment_head=len(GARMENTS)).eval()
    load_onnx_weights(again, data)
    with torch.no_grad():
        np.testing.assert_allclose(again(torch.from_numpy(x))[1].numpy(), want_g, atol=1e-4)
    with pytest.raises(ValueError, match=r"has 1 garment head\(s\), this net none"):
        load_onnx_weights(build_unet(len(CHANNELS), len(CLASSES)), data)
    # metadata naming other garment classes, or a head the graph lacks, is refused
    bad = dict(meta, garments=["none", "dress"])
    with pytest.raises(ValueError, match=r"bad\.onnx: net garment classes"):
        NetModel(append_metadata(data, META_KEY, json.dumps(bad)), "bad.onnx")
    plain = export_onnx(build_unet(len(CHANNELS), len(CLASSES)).eval(), len(CHANNELS), (160, 120))
    with pytest.raises(ValueError, match=r"nohead\.onnx: the net's graph .* garment scores"):
        NetModel(append_metadata(plain, META_KEY, json.dumps(meta)), "nohead.onnx")


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """Six procedural scenes (seed 11): shirts, t-shirts, pants, a textile, a hidden key part."""
    out = tmp_path_factory.mktemp("garment_scenes")
    generate_dataset(str(out), count=6, seed=11, textiles=0.2, hidden=0.2)
    return out


def test_a_tiny_training_with_the_head_learns_it_and_detect_reads_it(scenes, tmp_path):
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.training import train_net

    paths = sorted(str(p) for p in scenes.glob("*.pcd"))
    kw = dict(loader=load_sample, batch_size=2, cache_dir=str(tmp_path), garment_head=True)
    trained = train_net(paths, GraspDetectorConfig(), epochs=4, **kw)
    meta = json.loads(read_metadata(trained.data)[META_KEY])
    assert meta["garments"] == list(GARMENTS)
    assert "val_garments" in trained.history[-1]
    assert trained.history[-1]["loss"] < trained.history[0]["loss"]
    assert "garments right" in trained.summary()
    # a fine-tuning keeps the head, and detect runs the net with it
    tuned = train_net(paths[:3], GraspDetectorConfig(), base=trained.model, epochs=1, **kw)
    assert tuned.model.garments == GARMENTS
    f = tmp_path / "head.onnx"
    trained.save(f)
    detector = seam.load_detector(GraspDetectorConfig(keypart_detector="net"), str(f))
    from clothgrasp_ros.perception.pipeline import GraspDetector

    det = GraspDetector(GraspDetectorConfig(keypart_detector="net"), model=detector.model)
    frame = det.prepare(load_sample(paths[0]).cloud)
    prob, garment = detector.outputs(frame)
    assert prob.shape == (len(CLASSES), 120, 160) and garment.shape == (len(GARMENTS),)
    # the detector reads the head as net_garment_head says: a confident neck region on the
    # garment (hand-built outputs of the net) with the head calling the garment each class
    small = cv2.resize(frame.garment.astype(np.uint8), (160, 120), interpolation=cv2.INTER_NEAREST)
    rows, cols = np.nonzero(small)
    r, c = int(np.median(rows)), int(np.median(cols))
    region = np.zeros((120, 160), bool)
    region[r - 12 : r + 12, c - 12 : c + 12] = True
    region &= small > 0
    least = min_region_px(GraspDetectorConfig().net_min_area_px, (120, 160), frame.plane)
    assert np.count_nonzero(region) > least  # a region the area threshold keeps
    fake = np.zeros((len(CLASSES), 120, 160), np.float32)
    fake[CLASSES.index("garment")] = 1.0
    fake[:, region] = 0.0
    fake[CLASSES.index("neck_shirt"), region] = 0.9
    fake[CLASSES.index("garment"), region] = 0.1
    answers = {}
    for use in ("regions", "reject", "label", "both"):
        for head in ("none", "pants"):
            g = _g(*(0.7 if k == head else 0.1 for k in GARMENTS))
            model = detector.model
            model.outputs = lambda channels, g=g: (fake, g)  # this instance only
            cfg = GraspDetectorConfig(keypart_detector="net", net_garment_head=use)
            answers[use, head] = GraspDetector(cfg, model=model).detect_keypart(frame).label
    # a region under net_min_confidence: the fallback's, when the head is sure of a shirt
    fake[CLASSES.index("neck_shirt"), region] = 0.5
    fake[CLASSES.index("garment"), region] = 0.45
    fake[CLASSES.index("table"), region] = 0.05
    for head, off, want in (
        ("shirt", 0.7, "neck_shirt"),
        ("pants", 0.7, None),
        ("shirt", 0, None),
    ):
        g = _g(*(0.75 if k == head else 25 / 300 for k in GARMENTS))
        detector.model.outputs = lambda channels, g=g: (fake, g)
        cfg = GraspDetectorConfig(keypart_detector="net", net_fallback_garment=off)
        got = GraspDetector(cfg, model=detector.model).detect_keypart(frame)
        assert got.label == want, (head, off)
        if want:
            assert got.mask.any() and not (got.mask & ~frame.garment).any()
    assert answers == {
        ("regions", "none"): "neck_shirt",
        ("regions", "pants"): "neck_shirt",
        ("reject", "none"): None,
        ("reject", "pants"): "neck_shirt",
        ("label", "none"): "neck_shirt",  # of the garments, a shirt's 0.1 is the first best
        ("label", "pants"): "waist",
        ("both", "none"): None,
        ("both", "pants"): "waist",
    }
