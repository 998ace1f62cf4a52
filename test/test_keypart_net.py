"""The learned key-part detector, ``keypart_detector: net``: inference, model file, training.

The training tests (and the export checks) need torch (the ``learn`` extra)
and are skipped without it; the inference tests run the net through
``cv2.dnn`` only, one of them in a process where torch cannot be imported.
"""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from clothgrasp_ros.io.dataset import iter_dataset, load_sample
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart import detector as seam
from clothgrasp_ros.perception.keypart.net import NetDetector
from clothgrasp_ros.perception.keypart.net.channels import (
    CHANNELS,
    CLASSES,
    frame_channels,
    label_image,
)
from clothgrasp_ros.perception.keypart.net.detector import best_region
from clothgrasp_ros.perception.keypart.net.model import (
    META_KEY,
    NetModel,
    append_metadata,
    bundled_net_path,
    load_net,
    read_metadata,
)
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.generator import generate_dataset
from clothgrasp_ros.types import OrganizedCloud

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """Six procedural scenes (seed 11): shirts, t-shirts, pants, a textile, a hidden key part."""
    out = tmp_path_factory.mktemp("net_scenes")
    generate_dataset(str(out), count=6, seed=11, textiles=0.2, hidden=0.2)
    return out


@pytest.fixture(scope="module")
def tiny(scenes, tmp_path_factory):
    """A net trained one epoch on the six scenes, and its cache folder."""
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.training import train_net

    cache = tmp_path_factory.mktemp("net_cache")
    paths = sorted(str(p) for p in scenes.glob("*.pcd"))
    trained = train_net(
        paths, GraspDetectorConfig(), loader=load_sample, epochs=1, batch_size=2,
        cache_dir=str(cache),
    )  # fmt: skip
    path = tmp_path_factory.mktemp("net_model") / "tiny.onnx"
    trained.save(path)
    return trained, str(path), str(cache), paths


def _with_meta(data: bytes, **change) -> bytes:
    meta = json.loads(read_metadata(data)[META_KEY])
    meta.update(change)
    return append_metadata(data, META_KEY, json.dumps(meta))  # the last entry wins


# -------------------------------------------------------------------- the region rule
def _prob(h=30, w=40):
    p = np.zeros((len(CLASSES), h, w), np.float32)
    p[1] = 1.0  # garment everywhere
    return p


def _blob(p, k, rows, cols, value):
    p[:, rows, cols] = (1.0 - value) / (len(CLASSES) - 1)
    p[k, rows, cols] = value


def test_best_region_takes_the_most_confident_key_part():
    p = _prob()
    _blob(p, CLASSES.index("waist"), slice(2, 8), slice(2, 10), 0.7)
    _blob(p, CLASSES.index("neck_shirt"), slice(15, 22), slice(20, 30), 0.9)
    label, region, conf = best_region(p, 0.5, 10)
    assert label == "neck_shirt" and conf == pytest.approx(0.9)
    assert region.sum() == 7 * 10 and region[15:22, 20:30].all()


def test_no_region_passing_the_thresholds_is_no_detection():
    p = _prob()
    assert best_region(p, 0.5, 10) is None  # garment only: a textile
    _blob(p, CLASSES.index("neck_tshirt"), slice(5, 12), slice(5, 12), 0.45)
    assert best_region(p, 0.5, 10) is None  # not confident enough
    assert best_region(p, 0.4, 10)[0] == "neck_tshirt"
    _blob(p, CLASSES.index("waist"), slice(20, 22), slice(20, 22), 0.95)
    assert best_region(p, 0.9, 10) is None  # confident but too small


def test_merged_regions_join_a_key_part_split_between_classes():
    p = _prob()
    # one neck the net is unsure of: left half rather a shirt's, right half rather a waist
    p[:, 10:20, 10:30] = 0.0
    p[1, 10:20, 10:30] = 0.1
    p[2, 10:20, 10:20], p[4, 10:20, 10:20] = 0.6, 0.3
    p[2, 10:20, 20:30], p[4, 10:20, 20:30] = 0.35, 0.55
    assert best_region(p, 0.6, 150) is None  # per class: two halves of 100 px, 0.6 / 0.55
    label, region, conf = best_region(p, 0.6, 150, merge=True)
    assert label == "neck_shirt"  # 0.6 + 0.35 summed beat 0.3 + 0.55
    assert region.sum() == 200 and region[10:20, 10:30].all()
    assert conf == pytest.approx(0.9)
    # key parts together not above the garment: no region
    p[1, 10:20, 10:30] = 0.95
    assert best_region(p, 0.0, 1, merge=True) is None


def _flat_frame(garment, plane=None):
    """The fields of a Frame that the net detector's region step reads."""
    import types

    return types.SimpleNamespace(
        shape=garment.shape, garment=garment, garment_outline=garment, plane=plane
    )


def test_a_waistband_replaces_the_nets_waist_only_where_it_covers_it(monkeypatch):
    from clothgrasp_ros.perception.keypart.net import detector as net_detector

    det = NetDetector(GraspDetectorConfig(keypart_detector="net"), model=load_net())
    p = np.zeros((len(CLASSES), 120, 160), np.float32)
    p[1] = 1.0
    _blob(p, CLASSES.index("waist"), slice(20, 30), slice(100, 140), 0.9)  # 40 x 160 px
    garment = np.zeros((480, 640), bool)
    garment[60:400, 100:600] = True
    frame = _flat_frame(garment)
    net_region = np.zeros((480, 640), bool)  # the blob at the frame's scale (bilinear,
    net_region[80:120, 400:560] = True  # which leaves out its four corner pixels)
    for r, c in ((80, 400), (80, 559), (119, 400), (119, 559)):
        net_region[r, c] = False
    bands = {}
    monkeypatch.setattr(net_detector, "waist_band_region", lambda g, m, gap_px: bands["band"])
    # a band along another opening (the gap between flat legs), 2.5 % over the net's waist
    far = np.zeros((480, 640), bool)
    far[110:130, 100:416] = True
    bands["band"] = far
    label, mask, _ = det._region(frame, p)
    assert label == "waist" and np.array_equal(mask, net_region)
    # the band through the net's waist (covering all of it) is the region
    through = np.zeros((480, 640), bool)
    through[70:130, 300:600] = True
    bands["band"] = through
    assert np.array_equal(det._region(frame, p)[1], through)
    bands["band"] = None  # no band found: the net's region
    assert np.array_equal(det._region(frame, p)[1], net_region)


def test_the_least_area_is_a_share_of_the_view_at_any_resolution():
    det = NetDetector(GraspDetectorConfig(keypart_detector="net"), model=load_net())
    p = np.zeros((len(CLASSES), 120, 160), np.float32)
    p[1] = 1.0
    _blob(p, CLASSES.index("neck_shirt"), slice(40, 60), slice(60, 70), 0.9)  # 200 net px
    for rows, cols in ((480, 640), (240, 320), (960, 1280)):
        frame = _flat_frame(np.ones((rows, cols), bool))
        # 200 of 160 x 120 net pixels: 3,200 pixels of a 640 x 480 frame, over the 3,000
        assert det._region(frame, p)[0] == "neck_shirt", (rows, cols)
    small = np.zeros_like(p)
    small[1] = 1.0
    _blob(small, CLASSES.index("neck_shirt"), slice(40, 58), slice(60, 70), 0.9)  # 180 px
    for rows, cols in ((480, 640), (240, 320)):
        frame = _flat_frame(np.ones((rows, cols), bool))
        assert det._region(frame, small)[0] is None  # 2,880 of 640 x 480: under 3,000


def test_the_least_area_is_the_same_on_the_table_at_any_distance():
    from clothgrasp_ros.perception.keypart.net.detector import min_region_px

    # 3000 px of a 640 x 480 frame at 1 m: 187.5 px of the 160 x 120 net output
    assert min_region_px(3000, (120, 160)) == pytest.approx(187.5)
    assert min_region_px(3000, (120, 160), (0.0, 0.0, -1.0, 1.0)) == pytest.approx(187.5)
    assert min_region_px(3000, (120, 160), (0.0, 0.0, -1.0, 2.0)) == pytest.approx(187.5 / 4)
    assert min_region_px(3000, (120, 160), (0.0, 0.0, 2.0, -1.0)) == pytest.approx(187.5 * 4)
    # a tilted table: the distance along its unit normal, whatever the coefficients' scale
    n = np.array([0.6, 0.0, -0.8]) * 3.0
    assert min_region_px(3000, (120, 160), (*n, 3.0 * 1.25)) == pytest.approx(187.5 / 1.25**2)
    # no sensible table distance: bounded to 0.3-3 m
    assert min_region_px(3000, (120, 160), (0.0, 0.0, -1.0, 0.0)) == pytest.approx(187.5 / 0.09)
    assert min_region_px(3000, (60, 80), (0.0, 0.0, -1.0, 9.0)) == pytest.approx(187.5 / 4 / 9)

    det = NetDetector(GraspDetectorConfig(keypart_detector="net"), model=load_net())
    p = np.zeros((len(CLASSES), 120, 160), np.float32)
    p[1] = 1.0
    _blob(p, CLASSES.index("neck_shirt"), slice(40, 58), slice(60, 70), 0.9)  # 180 net px
    garment = np.ones((480, 640), bool)
    assert det._region(_flat_frame(garment, (0.0, 0.0, -1.0, 1.0)), p)[0] is None
    # the same region seen from 1.2 m covers 1.44 times the table: kept
    assert det._region(_flat_frame(garment, (0.0, 0.0, -1.0, 1.2)), p)[0] == "neck_shirt"
    big = np.zeros_like(p)
    big[1] = 1.0
    _blob(big, CLASSES.index("neck_shirt"), slice(40, 60), slice(60, 70), 0.9)  # 200 net px
    assert det._region(_flat_frame(garment, (0.0, 0.0, -1.0, 1.0)), big)[0] == "neck_shirt"
    # from 0.8 m the same pixels are 0.64 of that area: under the least
    assert det._region(_flat_frame(garment, (0.0, 0.0, -1.0, 0.8)), big)[0] is None


def test_labels_fill_the_visible_polygon_only():
    garment = np.zeros((480, 640), bool)
    garment[100:400, 100:500] = True
    kp = {"label": "waist", "polygon_uv": [[200, 120], [400, 120], [400, 200], [200, 200]]}
    y = label_image(kp, garment)
    assert y.shape == (120, 160) and y.dtype == np.uint8
    assert set(np.unique(y)) == {0, 1, CLASSES.index("waist")}
    assert (y == CLASSES.index("waist")).sum() == pytest.approx(50 * 20, rel=0.1)
    hidden = label_image(dict(kp, visible=False), garment)
    assert set(np.unique(hidden)) == {0, 1}


def test_channels_of_a_frame(scenes):
    s = next(iter_dataset(scenes))
    frame = GraspDetector().prepare(s.cloud)
    x = frame_channels(frame)
    assert x.shape == (len(CHANNELS), 120, 160) and x.dtype == np.float32
    assert np.isfinite(x).all()
    height, outline = x[CHANNELS.index("height")], x[CHANNELS.index("outline")]
    assert height[outline > 0.9].mean() > height[outline < 0.1].mean() + 0.001
    normals = x[1:4][:, outline > 0.99]
    assert np.median(np.linalg.norm(normals, axis=0)) > 0.9


def test_a_point_with_depth_but_no_x_has_no_height(scenes):
    # Before, the height's validity was z's alone: such a point's NaN height reached the net.
    s = next(iter_dataset(scenes))
    xyz = s.cloud.xyz.copy()
    xyz[100, 100, 0] = np.nan
    xyz[300, 300, 1] = np.nan
    cloud = OrganizedCloud(xyz=xyz, rgb=s.cloud.rgb, intrinsics=s.cloud.intrinsics)
    frame = GraspDetector().prepare(s.cloud)
    ref = frame_channels(frame)
    x = frame_channels(dataclasses.replace(frame, cloud=cloud))  # the same plane and masks
    assert np.isfinite(x).all()
    # the two blocks lose one pixel of 16; every other block is the intact cloud's
    h = CHANNELS.index("height")
    differ = np.argwhere(x[h] != ref[h])
    assert set(map(tuple, differ)) <= {(25, 25), (75, 75)}


def test_a_frame_of_another_aspect_ratio_is_seen_at_a_4_3_frames_scale():
    from clothgrasp_ros.perception.keypart.net.channels import content_box

    # (top, left, rows, cols, input rows, input cols) at 160 x 120
    assert content_box((480, 640)) == (0, 0, 120, 160, 120, 160)
    assert content_box((240, 320)) == (0, 0, 120, 160, 120, 160)
    assert content_box((480, 832)) == (0, 0, 120, 208, 120, 208)  # 4 px a net pixel
    assert content_box((480, 854)) == (0, 1, 120, 214, 120, 216)  # 213.5 rounded, then to 8
    assert content_box((720, 1280)) == (0, 1, 120, 213, 120, 216)
    assert content_box((576, 640)) == (0, 0, 144, 160, 144, 160)  # taller: the width fills
    assert content_box((424, 512)) == (2, 0, 132, 160, 136, 160)  # a Kinect v2's depth


def _widened(cloud, rows, cols):
    """The cloud centred in a larger frame of no depth (``tools/net_region_rules.py``'s)."""
    from tool_loader import load_tool

    return load_tool("net_region_rules").widened(cloud, rows, cols)[0]


def test_a_16_9_or_taller_frame_finds_the_key_part_where_the_4_3_one_does(scenes):
    det = GraspDetector(GraspDetectorConfig(keypart_detector="net"))
    samples = [s for s in iter_dataset(scenes) if (s.meta.get("keypart") or {}).get("visible")]
    assert samples
    for s in samples:
        ref = det.detect(s.cloud)
        assert ref.label == s.meta["keypart"]["label"], s.name
        ref_rc = np.argwhere(ref.keypart.mask).mean(axis=0)
        for top, left, rows, cols in ((0, 96, 480, 832), (48, 0, 576, 640)):
            wide = _widened(s.cloud, rows, cols)
            prob = det.keypart_detector.probabilities(det.prepare(wide))
            assert prob.shape == ((5, 120, 208) if cols == 832 else (5, 144, 160))
            d = det.detect(wide)
            assert d.label == ref.label and d.keypart.mask.shape == (rows, cols), s.name
            rc = np.argwhere(d.keypart.mask).mean(axis=0) - (top, left)
            assert np.abs(rc - ref_rc).max() < 12, (s.name, rc, ref_rc)


def test_examples_of_another_size_are_cut_around_the_garment_or_padded():
    from clothgrasp_ros.perception.keypart.net.channels import fit_size

    x = np.arange(2 * 4 * 12, dtype=np.float32).reshape(2, 4, 12)
    y = np.zeros((4, 12), np.uint8)
    y[1:3, 7:11] = 1  # the garment: columns 7-10, centre 9
    xo, yo = fit_size(x, y, (8, 4))
    np.testing.assert_array_equal(xo, x[:, :, 4:12])  # 5:13 kept within the example
    np.testing.assert_array_equal(yo, y[:, 4:12])
    y[:] = 0
    y[1:3, 2:4] = 2  # a key part at the left: columns 0-7
    np.testing.assert_array_equal(fit_size(x, y, (8, 4))[0], x[:, :, 0:8])
    # narrower and taller than (8, 4): padded with the table (0) on both sides, cut in rows
    x6 = np.ones((2, 6, 6), np.float32)
    y6 = np.zeros((6, 6), np.uint8)
    y6[4:6] = 1  # the garment's rows 4-5: the last four rows kept
    xo, yo = fit_size(x6, y6, (8, 4))
    assert xo.shape == (2, 4, 8) and yo.shape == (4, 8)
    np.testing.assert_array_equal(xo[:, :, [0, 7]], 0)
    np.testing.assert_array_equal(xo[:, :, 1:7], 1)
    np.testing.assert_array_equal(yo[:, 1:7], y6[2:6])
    # the training size itself: unchanged
    assert fit_size(x, y, (12, 4))[0] is x


def test_a_training_example_of_a_16_9_frame_has_the_nets_size(scenes, tmp_path):
    from clothgrasp_ros.perception.keypart.net.cache import make_example

    s = next(iter_dataset(scenes))
    s.cloud = _widened(s.cloud, 480, 832)
    s.mask = None  # the labels' garment: the frame's outline
    s.meta = dict(s.meta)
    poly = np.asarray(s.meta["keypart"]["polygon_uv"], float) + (96, 0)
    s.meta["keypart"] = dict(s.meta["keypart"], polygon_uv=poly.tolist())
    x, y = make_example(GraspDetectorConfig(), s, (160, 120))
    assert x.shape == (len(CHANNELS), 120, 160) and y.shape == (120, 160)
    assert (y >= 2).any() and (y == 1).any()


def test_colour_is_relative_to_the_table_blocks_off_the_outline():
    from types import SimpleNamespace

    from clothgrasp_ros.perception.keypart.net.channels import _relative_colour

    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:] = (200, 100, 50)  # the table
    rgb[:6, :8] = (0, 0, 0)  # a dark corner of the table, one block in 80: not the median
    rgb[24:, 32:] = (10, 110, 250)  # the garment, a quarter of the frame
    outline = np.zeros((48, 64), np.float32)
    outline[24:, 32:] = 1.0
    small_outline = outline.reshape(8, 6, 8, 8).mean(axis=(1, 3))
    frame = SimpleNamespace(cloud=SimpleNamespace(rgb=rgb))
    c = _relative_colour(frame, small_outline, (8, 8))
    assert c.shape == (8, 8, 3) and c.dtype == np.float32
    np.testing.assert_allclose(c[6, 6], np.array([-190, 10, 200]) / 255.0, atol=1e-6)
    np.testing.assert_allclose(c[2, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(c[0, 0], -np.array([200, 100, 50]) / 255.0, atol=1e-6)
    # no colour: zeros
    frame = SimpleNamespace(cloud=SimpleNamespace(rgb=None))
    np.testing.assert_array_equal(_relative_colour(frame, small_outline, (8, 8)), 0)


def test_block_means_leave_out_invalid_pixels():
    from clothgrasp_ros.perception.keypart.net.channels import resize_valid

    v = np.arange(4 * 8 * 3, dtype=np.float32).reshape(4, 8, 3)
    ok = np.ones((4, 8), bool)
    ok[0, 0] = False
    v[0, 0] = np.nan  # left out, not spread
    ok[2:, 4:] = False  # a block with no valid pixel: 0
    got = resize_valid(v, ok, (2, 1))
    assert got.shape == (1, 2, 3) and np.isfinite(got).all()
    # the left block: the mean over its 15 valid pixels; the right one over the top half
    np.testing.assert_allclose(got[0, 0], v[:, :4][ok[:, :4]].mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(got[0, 1], v[:2, 4:].reshape(-1, 3).mean(axis=0), rtol=1e-6)
    ok[:] = False
    np.testing.assert_array_equal(resize_valid(v, ok, (2, 1)), 0)


def test_block_means_over_the_valid_box_are_the_full_frames_bit_for_bit():
    from clothgrasp_ros.perception.keypart.net.channels import _block_mean, resize_valid

    rng = np.random.default_rng(5)
    for trial in range(20):
        v = rng.standard_normal((480, 640, 3)).astype(np.float32)
        ok = np.zeros((480, 640), bool)
        r0, c0 = rng.integers(0, 400), rng.integers(0, 560)
        r1, c1 = r0 + rng.integers(1, 80), c0 + rng.integers(1, 80)  # any alignment to blocks
        ok[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < 0.8
        v[~ok] = np.nan  # what lies outside is never read
        got = resize_valid(v, ok, (160, 120))
        np.testing.assert_array_equal(got, _block_mean(v, ok, (160, 120)))
        assert np.isfinite(got).all() and got.any()
        # one channel too (the height)
        np.testing.assert_array_equal(
            resize_valid(v[..., 0], ok, (160, 120)), _block_mean(v[..., 0], ok, (160, 120))
        )


def test_median_of_levels_is_numpys():
    from clothgrasp_ros.perception.keypart.net.channels import _median_levels

    rng = np.random.default_rng(6)
    for n in list(range(1, 12)) + [100, 101, 19200]:
        for lo, hi in ((0, 256), (120, 124)):  # spread, and many ties
            u = rng.integers(lo, hi, (n, 3)).astype(np.uint8)
            want = np.median(u.astype(np.float32) * np.float32(1.0 / 255.0), axis=0)
            got = _median_levels(u)
            assert got.dtype == np.float32
            np.testing.assert_array_equal(got, want)


def test_a_subset_of_channels_is_the_same_as_those_of_all(scenes):
    det = GraspDetector()
    frame = det.prepare(next(iter_dataset(scenes)).cloud)
    full = frame_channels(frame)
    some = ("outline", "height", "db")
    np.testing.assert_array_equal(
        frame_channels(frame, channels=some), full[[CHANNELS.index(c) for c in some]]
    )
    with pytest.raises(ValueError, match=r"channels: unknown \['ir'\]"):
        frame_channels(frame, channels=("height", "ir"))


def test_augmentation_keeps_labels_heights_and_is_seeded():
    from clothgrasp_ros.perception.keypart.net.augment import augment

    rng = np.random.default_rng(5)
    x = rng.normal(0, 0.1, (len(CHANNELS), 120, 160)).astype(np.float32)
    x[CHANNELS.index("height")] = np.abs(x[0])
    y = np.zeros((120, 160), np.uint8)
    y[30:90, 40:120] = 1
    y[50:60, 70:80] = CLASSES.index("waist")
    x0, y0 = x.copy(), y.copy()
    for seed in range(20):
        xa, ya = augment(x, y, np.random.default_rng(seed))
        assert xa.shape == x.shape and xa.dtype == np.float32 and ya.shape == y.shape
        assert set(np.unique(ya)) <= {0, 1, CLASSES.index("waist")}
        assert (xa[CHANNELS.index("height")] >= 0).all()
        xb, yb = augment(x, y, np.random.default_rng(seed))
        np.testing.assert_array_equal(xa, xb)
        np.testing.assert_array_equal(ya, yb)
    np.testing.assert_array_equal(x, x0)  # the input is not changed
    np.testing.assert_array_equal(y, y0)


# -------------------------------------------------------------------- export
# the bundled widths, and no full-resolution level (space to depth)
WIDTHS = [(8, 16, 32, 64), (0, 16, 32, 64)]


@pytest.mark.parametrize("widths", WIDTHS)
def test_onnx_equals_torch_and_onnxruntime_equals_cv2(widths):
    torch = pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.unet import build_unet, export_onnx

    torch.manual_seed(3)
    net = build_unet(len(CHANNELS), len(CLASSES), widths).eval()
    x = np.random.default_rng(0).normal(size=(1, len(CHANNELS), 120, 160)).astype(np.float32)
    with torch.no_grad():
        want = net(torch.from_numpy(x)).numpy()
    data = export_onnx(net, len(CHANNELS), (160, 120))
    import cv2

    cvnet = cv2.dnn.readNetFromONNX(np.frombuffer(data, np.uint8))
    cvnet.setInput(x)
    got = cvnet.forward()
    np.testing.assert_allclose(got, want, atol=1e-4)
    ort = pytest.importorskip("onnxruntime")
    sess = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(sess.run(None, {"channels": x})[0], got, atol=1e-4)


# -------------------------------------------------------------------- training
@pytest.mark.parametrize("widths", WIDTHS)
def test_an_untrained_nets_export_reads_back_with_its_shared_biases(widths):
    torch = pytest.importorskip("torch")
    import onnx

    from clothgrasp_ros.perception.keypart.net.unet import (
        build_unet,
        export_onnx,
        load_onnx_weights,
    )

    torch.manual_seed(3)
    net = build_unet(len(CHANNELS), len(CLASSES), widths).eval()
    data = export_onnx(net, len(CHANNELS), (160, 120))
    # the exporter keeps one copy of the equal (zero) folded biases, the others by Identity
    assert any(n.op_type == "Identity" for n in onnx.load_from_string(data).graph.node)
    torch.manual_seed(4)
    again = build_unet(len(CHANNELS), len(CLASSES), widths)
    load_onnx_weights(again, data)
    x = torch.from_numpy(np.random.default_rng(2).normal(size=(1, len(CHANNELS), 120, 160)))
    with torch.no_grad():
        np.testing.assert_allclose(again.eval()(x.float()), net(x.float()), atol=1e-5)


def test_tiny_training_lowers_the_loss_and_the_net_runs_in_detect(tiny, scenes):
    torch = pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.training import examples
    from clothgrasp_ros.perception.keypart.net.unet import (
        build_unet,
        export_onnx,
        load_onnx_weights,
    )

    trained, path, cache, paths = tiny
    _, X, Y, _ = examples(paths, GraspDetectorConfig(), load_sample, cache_dir=cache)

    def loss(model):
        z = model.forward(model.normalise(X[0]))
        for x in X[1:]:
            z = np.concatenate([z, model.forward(model.normalise(x))])
        return float(
            torch.nn.functional.cross_entropy(torch.from_numpy(z), torch.from_numpy(Y).long())
        )

    torch.manual_seed(0)  # the trainer's initial weights (seed 0)
    start = build_unet(len(CHANNELS), len(CLASSES))
    meta = read_metadata(trained.data)[META_KEY]
    first = NetModel(
        append_metadata(export_onnx(start, len(CHANNELS), (160, 120)), META_KEY, meta), "initial"
    )
    assert loss(trained.model) < loss(first)
    load_onnx_weights(start, trained.data)  # read back (fine-tuning): the same net
    x = trained.model.normalise(X[0])
    with torch.no_grad():
        again = start.eval()(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(again, trained.model.forward(x), atol=1e-4)
    assert len(trained.history) == 1 and np.isfinite(trained.history[0]["loss"])

    det = GraspDetector(GraspDetectorConfig(keypart_detector="net", model_path=path))
    assert isinstance(det.keypart_detector, NetDetector)
    for s in iter_dataset(scenes):
        got = det.detect(s.cloud)
        assert got.keypart.mask.shape == s.cloud.shape
        if got.label is not None:
            assert got.keypart.mask.any() and len(got.contour_uv) >= 3
            u, v = got.grasp_uv.T
            assert got.garment[v, u].all() if len(u) else True
        assert "keypart_net" in got.timings_ms


def test_scene_stages_in_two_processes_give_the_same_examples(scenes):
    from clothgrasp_ros.perception.keypart.net.training import examples

    paths = sorted(str(p) for p in scenes.glob("*.pcd"))[:4]
    one = examples(paths, GraspDetectorConfig(), load_sample)
    two = examples(paths, GraspDetectorConfig(), load_sample, jobs=2)
    assert one[0] == two[0] == [os.path.basename(p)[:-4] for p in paths]
    np.testing.assert_array_equal(one[1], two[1])
    np.testing.assert_array_equal(one[2], two[2])
    np.testing.assert_array_equal(one[3], two[3])


def test_training_resumes_from_its_checkpoint_and_is_deterministic(tiny):
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.training import train_net

    trained, _, cache, paths = tiny
    ckpts = [f for f in os.listdir(cache) if f.startswith("run-")]
    assert len(ckpts) == 1
    again = train_net(
        paths, GraspDetectorConfig(), loader=load_sample, epochs=1, batch_size=2, cache_dir=cache
    )
    assert again.data == trained.data
    assert json.dumps(again.history) == json.dumps(trained.history)
    with pytest.raises(TypeError):
        train_net(paths, loader=load_sample, cache_dir=cache, max_negatives=1)


def test_a_dataset_made_again_with_the_same_names_does_not_resume_the_old_run(tiny, tmp_path):
    pytest.importorskip("torch")
    import shutil

    from clothgrasp_ros.perception.keypart.net.training import train_net

    trained, _, cache, paths = tiny
    # the same sample names, other content (a dataset regenerated by a newer engine)
    again = tmp_path / "again"
    again.mkdir()
    for p in paths:
        for f in (p, p[:-4] + ".json", p[:-4] + "_mask.png"):
            if os.path.exists(f):
                shutil.copy(f, again / os.path.basename(f))
    flip = sorted(again.glob("*.pcd"))
    for a, b in zip(flip, flip[1:] + flip[:1]):  # each name gets another sample's files
        for ext in (".pcd", ".json", "_mask.png"):
            src = str(b)[:-4] + ext
            if os.path.exists(src):
                shutil.copy(src, str(a)[:-4] + ext + ".new")
    for f in again.glob("*.new"):
        os.replace(f, str(f)[:-4])
    new_paths = sorted(str(p) for p in again.glob("*.pcd"))
    kw = dict(loader=load_sample, epochs=1, batch_size=2, cache_dir=cache)
    before = {f for f in os.listdir(cache) if f.startswith("run-")}
    other = train_net(new_paths, GraspDetectorConfig(), **kw)
    after = {f for f in os.listdir(cache) if f.startswith("run-")}
    assert len(after - before) == 1  # a run of its own, not the old checkpoint
    assert json.dumps(other.history) != json.dumps(trained.history)


def test_default_epochs_give_a_small_dataset_enough_examples(tiny, monkeypatch):
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net import training

    _, path, cache, paths = tiny
    monkeypatch.setattr(training, "DEFAULT_EPOCHS", 1)
    monkeypatch.setattr(training, "MIN_EXAMPLES", 12)
    kw = dict(loader=load_sample, batch_size=3, cache_dir=cache)
    scratch = training.train_net(paths, **kw)
    n = scratch.n_train
    assert len(scratch.history) == -(-12 // n) > 1  # from scratch: at least 12 examples
    tuned = training.train_net(paths, base=path, **kw)
    assert len(tuned.history) == 1  # fine-tuning: the default epochs


def test_a_fine_tuning_starts_at_its_own_learning_rate(tiny, monkeypatch):
    torch = pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net import training

    _, path, cache, paths = tiny
    rates = []
    real_adam = torch.optim.Adam

    def adam(params, lr):
        rates.append(lr)
        return real_adam(params, lr=lr)

    monkeypatch.setattr(torch.optim, "Adam", adam)
    kw = dict(loader=load_sample, batch_size=3, cache_dir=cache, epochs=1)
    training.train_net(paths, **kw)
    training.train_net(paths, base=path, **kw)
    training.train_net(paths, base=path, lr=2e-4, **kw)
    assert rates == [training.LR_SCRATCH, training.LR_FINE_TUNE, 2e-4]
    assert training.LR_FINE_TUNE < training.LR_SCRATCH
    for bad in (0, -1e-3, 1.5, float("nan"), "fast"):
        with pytest.raises(ValueError, match="lr must be"):
            training.train_net(paths, lr=bad, **kw)


def _convs_by_module(path):
    """{top-level module name: its convolutions' and linear layers' weights} of a net file."""
    torch = pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.ensemble import torch_net

    out = {}
    for name, m in torch_net(load_net(path)).named_modules():
        if isinstance(m, (torch.nn.Conv2d, torch.nn.Linear)):
            out.setdefault(name.split(".")[0], []).append(m.weight.detach().numpy().copy())
    return out


@pytest.mark.parametrize(
    "layers, kept, learnt",
    [
        ("decoder", ("enc0", "enc1", "enc2", "mid"), ("dec2", "dec1", "dec0", "head")),
        ("head", ("enc0", "mid", "dec2", "dec0"), ("head",)),
    ],
)
def test_a_fine_tuning_of_some_layers_keeps_the_others_as_the_bases(
    tiny, tmp_path, layers, kept, learnt
):
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net import training

    _, path, cache, paths = tiny
    tuned = training.train_net(paths, loader=load_sample, batch_size=3, cache_dir=cache,
                               epochs=1, base=path, train_layers=layers)  # fmt: skip
    out = tmp_path / f"{layers}.onnx"
    tuned.save(out)
    assert load_net(str(out)).meta["trained"]["train_layers"] == layers
    before, after = _convs_by_module(path), _convs_by_module(str(out))
    for name in kept:  # the round trip through the export's folding: float rounding only
        for a, b in zip(before[name], after[name]):
            np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-7)
    for name in learnt:
        assert any(np.abs(b - a).max() > 1e-4 for a, b in zip(before[name], after[name])), name


def test_train_layers_are_refused_from_scratch_or_unknown(tiny):
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.training import train_net

    _, path, cache, paths = tiny
    kw = dict(loader=load_sample, epochs=1, cache_dir=cache)
    with pytest.raises(ValueError, match="train_layers 'decoder' keeps a base net's layers"):
        train_net(paths, train_layers="decoder", **kw)
    with pytest.raises(ValueError, match="train_layers must be one of"):
        train_net(paths, base=path, train_layers="encoder", **kw)


def test_the_papers_protocol_trains_and_evaluates_a_net(scenes, tmp_path, monkeypatch):
    pytest.importorskip("torch")
    from clothgrasp_ros import cli
    from clothgrasp_ros.perception.keypart.net import training

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(training, "DEFAULT_EPOCHS", 1)
    monkeypatch.setattr(training, "MIN_EXAMPLES", 1)
    out = tmp_path / "eval.json"
    argv = ["evaluate", "--dataset", str(scenes), "--train-split", "0.5", "--quiet"]
    assert cli.main(argv + ["-p", "keypart_detector:=net", "--json", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got["protocol"]["train_samples"] + got["protocol"]["test_samples"] == 6
    assert len(got["records"]) == got["protocol"]["test_samples"]


def test_an_interrupted_training_resumes_where_it_stopped(tiny, tmp_path, monkeypatch):
    pytest.importorskip("torch")
    import shutil

    from clothgrasp_ros.perception.keypart.net import training

    _, _, cache, paths = tiny
    for d in ("whole", "cut"):
        shutil.copytree(cache, tmp_path / d)  # the scene cache, without the tiny run's checkpoint
        for f in (tmp_path / d).glob("run-*"):
            f.unlink()
    kw = dict(loader=load_sample, epochs=2, batch_size=3)
    calls, stop = [], [None]
    real = training.augment

    def counted(x, y, rng):
        calls.append(1)
        if stop[0] is not None and len(calls) > stop[0]:
            raise KeyboardInterrupt
        return real(x, y, rng)

    monkeypatch.setattr(training, "augment", counted)
    whole = training.train_net(paths, cache_dir=str(tmp_path / "whole"), **kw)
    per_epoch = len(calls) // 2
    calls.clear()
    stop[0] = per_epoch  # interrupted in the second epoch
    with pytest.raises(KeyboardInterrupt):
        training.train_net(paths, cache_dir=str(tmp_path / "cut"), **kw)
    calls.clear()
    stop[0] = None
    resumed = training.train_net(paths, cache_dir=str(tmp_path / "cut"), **kw)
    assert len(calls) == per_epoch  # only the second epoch was run again
    assert resumed.data == whole.data


def test_own_frames_are_repeated_to_their_share_of_an_epoch():
    from clothgrasp_ros.perception.keypart.net.training import epoch_indices

    train = np.ones(220, bool)
    own = np.arange(220) < 20
    idx = epoch_indices(train, own, 0.5)  # 20 own frames beside 200 scenes: each 10 times
    assert np.array_equal(np.bincount(idx, minlength=220), np.where(own, 10, 1))
    third = np.bincount(epoch_indices(train, own, 0.25), minlength=220)
    assert third[0] == 3 and third[20] == 1  # 60 of 260 examples: round(1/3 * 200 / 20)
    train[:18] = False  # held-out frames are not repeated; a share below 1 each stays 1
    idx = epoch_indices(train, own, 0.01)
    assert np.array_equal(np.bincount(idx, minlength=220), train.astype(int))
    assert np.array_equal(epoch_indices(train), np.flatnonzero(train))
    assert np.array_equal(epoch_indices(train, np.ones(220, bool), 0.5), np.flatnonzero(train))


def test_train_net_refuses_a_bad_own_share(tiny):
    pytest.importorskip("torch")
    from clothgrasp_ros.perception.keypart.net.training import train_net

    _, _, cache, paths = tiny
    kw = dict(loader=load_sample, epochs=1, cache_dir=cache)
    for share, own, match in (
        (1.0, [True] + [False] * 5, "own_share must be a number in"),
        (0.5, None, "own_share needs own"),
        (0.5, [True] * 2, "one bool per sample"),
        (0.5, [False] * 6, "both the own frames and other samples"),
    ):
        with pytest.raises(ValueError, match=match):
            train_net(paths, own=own, own_share=share, **kw)


def test_train_command_trains_and_fine_tunes_a_net(tiny, scenes, tmp_path, monkeypatch, capsys):
    pytest.importorskip("torch")
    from clothgrasp_ros import cli

    _, path, cache, _ = tiny
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    out = tmp_path / "tuned.onnx"
    argv = ["train", "--detector", "net", "--dataset", str(scenes), "--out", str(out)]
    assert cli.main(argv + ["--base", path, "--epochs", "1", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "net trained on" in captured.out and "from scratch" not in captured.err
    tuned = NetModel(out.read_bytes(), str(out))
    base = NetModel(open(path, "rb").read(), path)
    np.testing.assert_array_equal(tuned.mean, base.mean)  # fine-tuning keeps the normalisation
    assert cli.main(argv + ["--max-negatives", "2", "--quiet"]) == 2
    assert "takes no --max-negatives" in capsys.readouterr().err
    assert cli.main(argv + ["--base", path, "--epochs", "1", "--lr", "0", "--quiet"]) == 2
    assert "lr must be a number in (0, 1), got 0.0" in capsys.readouterr().err
    assert cli.main(argv + ["--train-layers", "decoder", "--epochs", "1", "--quiet"]) == 2
    assert "--train-layers decoder: keeps a --base net's other layers" in capsys.readouterr().err
    paper = argv + ["--detector", "paper", "--base", path, "--train-layers", "head", "--quiet"]
    assert cli.main(paper) == 2
    assert "keypart_detector 'paper' takes no --train-layers" in capsys.readouterr().err
    # the loss's class weights: recorded in the net's metadata, checked, the net's only
    weighted = tmp_path / "weighted.onnx"
    heavy = ["--base", path, "--epochs", "1", "--weight-power", "1", "--quiet"]
    assert cli.main(argv[:-1] + [str(weighted)] + heavy) == 0
    capsys.readouterr()
    assert NetModel(weighted.read_bytes(), str(weighted)).meta["trained"]["weight_power"] == 1.0
    assert "weight_power" not in tuned.meta["trained"]  # the default, 0.5
    assert cli.main(argv + ["--weight-power", "-1", "--quiet"]) == 2
    assert "--weight-power must be a number in [0, 4], got -1.0" in capsys.readouterr().err
    paper = argv + ["--detector", "paper", "--weight-power", "1", "--quiet"]
    assert cli.main(paper) == 2
    assert "keypart_detector 'paper' takes no --weight-power" in capsys.readouterr().err


def test_train_command_takes_several_datasets_and_some_channels(
    scenes, tmp_path, monkeypatch, capsys
):
    pytest.importorskip("torch")
    from clothgrasp_ros import cli

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    cache = tmp_path / "xdg" / "clothgrasp" / "net"
    # a second dataset: links to three of the scenes (a subset, as for a learning curve)
    links = tmp_path / "subset"
    links.mkdir()
    for p in sorted(scenes.glob("*"))[:9]:
        (links / p.name).symlink_to(p)
    out = tmp_path / "some.onnx"
    argv = ["train", "--detector", "net", "--dataset", str(scenes), "--out", str(out), "--quiet"]
    assert cli.main(argv + ["--epochs", "1", "--channels", "height,outline"]) == 0
    capsys.readouterr()
    entries = sorted(f.name for f in cache.glob("*.npz"))
    assert cli.main(argv + ["--dataset", str(links), "--epochs", "1"]) == 0
    assert "trained on" in capsys.readouterr().out
    # the linked samples are the same files: their cache entries are reused
    assert sorted(f.name for f in cache.glob("*.npz")) == entries
    model = NetModel(out.read_bytes(), str(out))
    assert model.meta["trained"]["samples"] + model.meta["trained"]["held_out"] == 6 + 3
    two = tmp_path / "two.onnx"
    assert cli.main(argv[:-3] + ["--out", str(two), "--epochs", "1", "--quiet",
                                 "--channels", "height,outline"]) == 0  # fmt: skip
    assert NetModel(two.read_bytes(), str(two)).channels == ("height", "outline")
    det = GraspDetector(GraspDetectorConfig(keypart_detector="net", model_path=str(two)))
    assert det.detect(next(iter_dataset(scenes)).cloud).keypart.mask.shape == (480, 640)
    # --labels labels the first --dataset (one's own frames), the others carry their own
    mixed = tmp_path / "mixed.onnx"
    first = ["train", "--detector", "net", "--dataset", str(links), "--labels", str(links)]
    assert cli.main(first + ["--dataset", str(scenes), "--out", str(mixed), "--epochs", "1",
                             "--quiet"]) == 0  # fmt: skip
    meta = NetModel(mixed.read_bytes(), str(mixed)).meta["trained"]
    assert meta["samples"] + meta["held_out"] == 3 + 6
    # the own frames repeated to half of each epoch: the first dataset's samples are the own
    # ones, and it needs a second dataset
    from clothgrasp_ros.perception.keypart.net import training

    calls = []
    real_epoch_indices = training.epoch_indices

    def recorded(train, own=None, own_share=None):
        calls.append((list(own), own_share))
        return real_epoch_indices(train, own, own_share)

    monkeypatch.setattr(training, "epoch_indices", recorded)
    assert cli.main(first + ["--dataset", str(scenes), "--out", str(mixed), "--epochs", "1",
                             "--own-share", "0.5", "--quiet"]) == 0  # fmt: skip
    assert calls == [([True] * 3 + [False] * 6, 0.5)]
    capsys.readouterr()
    assert cli.main(first + ["--out", str(mixed), "--own-share", "0.5", "--quiet"]) == 2
    assert "--own-share needs a second --dataset" in capsys.readouterr().err
    assert cli.main(argv + ["--channels", "height,ir"]) == 2
    assert "channels must be distinct names" in capsys.readouterr().err
    paper = ["train", "--detector", "paper", "--dataset", str(scenes), "--out", str(out)]
    assert cli.main(paper + ["--channels", "height", "--quiet"]) == 2
    assert "takes no --channels" in capsys.readouterr().err
    assert cli.main(paper + ["--dataset", str(links), "--own-share", "0.5", "--quiet"]) == 2
    assert "takes no --own-share" in capsys.readouterr().err
    assert cli.main(paper + ["--lr", "1e-3", "--quiet"]) == 2
    assert "takes no --lr" in capsys.readouterr().err
    assert cli.main(paper + ["--widths", "8,16,32,64", "--quiet"]) == 2
    assert "takes no --widths" in capsys.readouterr().err


def test_train_command_widths(scenes, tmp_path, monkeypatch, capsys):
    pytest.importorskip("torch")
    from clothgrasp_ros import cli

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    out = tmp_path / "wide.onnx"
    argv = ["train", "--detector", "net", "--dataset", str(scenes), "--out", str(out), "--quiet"]
    assert cli.main(argv + ["--epochs", "1", "--widths", "16,16,32,32"]) == 0
    model = NetModel(out.read_bytes(), str(out))
    assert model.meta["arch"]["widths"] == [16, 16, 32, 32]
    det = GraspDetector(GraspDetectorConfig(keypart_detector="net", model_path=str(out)))
    assert det.detect(next(iter_dataset(scenes)).cloud).keypart.mask.shape == (480, 640)
    # no full-resolution level: two blocks of two convolutions fewer, the same answers' shapes
    half = tmp_path / "half.onnx"
    argv_half = [a if a != str(out) else str(half) for a in argv]
    assert cli.main(argv_half + ["--epochs", "1", "--widths", "0,16,32,64"]) == 0
    model = NetModel(half.read_bytes(), str(half))
    assert model.meta["arch"]["widths"] == [0, 16, 32, 64]
    import onnx

    convs = [n for n in onnx.load_from_string(model.data).graph.node if n.op_type == "Conv"]
    assert len(convs) == 11  # 5 blocks of 2 and the head (the full U-Net: 7 blocks)
    det = GraspDetector(GraspDetectorConfig(keypart_detector="net", model_path=str(half)))
    prob = det.keypart_detector.probabilities(det.prepare(next(iter_dataset(scenes)).cloud))
    assert prob.shape == (len(CLASSES), 120, 160)
    capsys.readouterr()
    for bad in ("8,16,32", "8,16,32,0", "8,0,32,64", "8,16,x,64"):
        assert cli.main(argv + ["--widths", bad]) == 2
        assert "--widths must be four integers" in capsys.readouterr().err
    assert cli.main(argv + ["--widths", "8,16,32,64", "--base", "bundled"]) == 2
    assert "keeps its --base net's widths" in capsys.readouterr().err


# -------------------------------------------------------------------- the model file
def test_nets_of_other_channels_classes_or_version_are_refused(tiny, tmp_path):
    trained, _, _, _ = tiny
    cases = {
        "channels": _with_meta(trained.data, channels=["height", "ir"]),
        "classes": _with_meta(trained.data, classes=["table", "garment"]),
        "version": _with_meta(trained.data, version=99),
    }
    for what, data in cases.items():
        f = tmp_path / f"bad_{what}.onnx"
        f.write_bytes(data)
        config = GraspDetectorConfig(keypart_detector="net")
        with pytest.raises(ValueError, match=rf"bad_{what}\.onnx: net (format )?{what}"):
            seam.load_detector(config, str(f))
    # known channels, but fewer than the graph takes: refused when loaded
    few = tmp_path / "few.onnx"
    few.write_bytes(_with_meta(trained.data, channels=["height", "nx"], mean=[0, 0], std=[1, 1]))
    with pytest.raises(
        ValueError, match=r"few\.onnx: the net's graph does not take .* 2 channels"
    ):
        seam.load_detector(GraspDetectorConfig(keypart_detector="net"), str(few))
    from clothgrasp_ros.perception.keypart.net.unet import build_unet, export_onnx

    plain = tmp_path / "plain.onnx"
    plain.write_bytes(export_onnx(build_unet(len(CHANNELS), len(CLASSES)), 8, (160, 120)))
    with pytest.raises(ValueError, match=r"plain\.onnx: not a clothgrasp key-part net"):
        seam.load_detector(GraspDetectorConfig(keypart_detector="net"), str(plain))
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\xff\xff\xff")
    with pytest.raises(ValueError, match=r"junk\.onnx: not an ONNX model"):
        seam.load_detector(GraspDetectorConfig(keypart_detector="net"), str(junk))


def test_inference_runs_with_torch_unimportable(tiny, scenes):
    net = bundled_net_path() if os.path.isfile(bundled_net_path()) else tiny[1]
    sample = sorted(str(p) for p in scenes.glob("*.pcd"))[0]
    code = textwrap.dedent(
        f"""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("torch", "onnx", "onnxruntime"):
                    raise ImportError("blocked: " + name)
        sys.meta_path.insert(0, Block())
        from clothgrasp_ros.io.dataset import load_sample
        from clothgrasp_ros.perception.config import GraspDetectorConfig
        from clothgrasp_ros.perception.pipeline import GraspDetector
        det = GraspDetector(GraspDetectorConfig(keypart_detector="net", model_path={net!r}))
        got = det.detect(load_sample({sample!r}).cloud)
        assert "torch" not in sys.modules
        print("ok", got.label)
        """
    )
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("ok")


def test_the_bundled_net_ships_and_loads():
    config = GraspDetectorConfig(keypart_detector="net")
    assert os.path.isfile(bundled_net_path())  # package_data: a user's install has it
    det = seam.load_detector(config)
    assert isinstance(det, NetDetector)
    assert tuple(det.model.meta["classes"]) == tuple(CLASSES)


def test_bundled_net_answers_the_six_scenes(scenes):
    if not os.path.isfile(bundled_net_path()):
        pytest.skip("no bundled net")
    det = GraspDetector(GraspDetectorConfig(keypart_detector="net"))
    answers = []
    for s in iter_dataset(scenes):
        kp = s.meta.get("keypart") or {}
        want = kp.get("label") if kp.get("visible", True) and kp.get("label") != "none" else None
        got = det.detect(s.cloud)
        answers.append((want, got.label))
        if want is not None:
            u, v = got.grasp_uv.T
            assert got.garment[v, u].all(), s.name
    assert all(w == g for w, g in answers), answers
    assert None in {w for w, _ in answers} and len({w for w, _ in answers}) == 4  # all kinds
