"""Segmentation by height and colour (perception/segmentation_rgbd.py), on hand-built scenes
and against the labelled real frames."""

import pathlib

import numpy as np
import pytest

from clothgrasp_ros.perception.scene.outline import components_within, segment_garment_rgbd
from clothgrasp_ros.types import OrganizedCloud

H, W = 240, 320
FX = 262.5


def _scene(seed=0, noise=0.0015):
    """A table 1 m away (camera looking straight down), grey-white, with a red garment
    rectangle 3 mm high (thinner than the 6 mm seed height, about the sensor's noise) and a
    folded flap 12 mm high on it."""
    rng = np.random.default_rng(seed)
    z = np.full((H, W), 1.0, np.float32) + rng.normal(0, noise, (H, W)).astype(np.float32)
    rgb = np.full((H, W, 3), 215, np.uint8)
    garment = np.zeros((H, W), bool)
    garment[60:180, 80:240] = True
    z[garment] -= 0.003
    z[100:140, 120:200] -= 0.009  # the flap: 12 mm in all
    rgb[garment] = (150, 30, 40)
    return z, rgb, garment


def _cloud(z, rgb):
    rr, cc = np.mgrid[0:H, 0:W].astype(np.float32)
    x = (cc - W / 2) * z / FX
    y = (rr - H / 2) * z / FX
    return OrganizedCloud(np.stack([x, y, z], -1), rgb)


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_thin_coloured_garment_is_found_whole():
    z, rgb, truth = _scene()
    m = segment_garment_rgbd(_cloud(z, rgb), rgb)
    assert _iou(m, truth) > 0.96  # the outline within a pixel or two


def test_dark_garment_without_depth_is_found_by_colour():
    z, rgb, truth = _scene()
    rgb[truth] = (25, 25, 30)  # black cloth
    z[70:170, 90:115] = np.nan  # the sensor sees no depth on part of it
    m = segment_garment_rgbd(_cloud(z, rgb), rgb)
    assert _iou(m, truth) > 0.97


def test_a_table_coloured_patch_standing_nowhere_is_not_garment():
    z, rgb, truth = _scene()
    rgb[:, 290:] = (150, 150, 150)  # a shading band / stain along the border, flat
    m = segment_garment_rgbd(_cloud(z, rgb), rgb)
    assert not m[:, 290:].any() and _iou(m, truth) > 0.96


def test_opening_onto_the_table_stays_a_hole_and_a_raised_crease_is_filled():
    z, rgb, truth = _scene()
    # a neck opening: table height and table colour, inside the garment
    z[70:90, 90:110] = 1.0
    rgb[70:90, 90:110] = 215
    # a shaded crease on the flap: table-like colour, but 12 mm above the table
    rgb[110:130, 150:170] = 200
    m = segment_garment_rgbd(_cloud(z, rgb), rgb)
    assert not m[75:85, 95:105].any()
    assert m[112:128, 152:168].all()


def test_nothing_on_the_table_and_bad_input():
    z = np.full((H, W), 1.0, np.float32)
    rgb = np.full((H, W, 3), 215, np.uint8)
    assert not segment_garment_rgbd(_cloud(z, rgb), rgb).any()
    nan = np.full((H, W), np.nan, np.float32)
    assert not segment_garment_rgbd(_cloud(nan, rgb), rgb).any()
    with pytest.raises(ValueError, match="rgb must have shape"):
        segment_garment_rgbd(_cloud(z, rgb), rgb[:10])
    with pytest.raises(ValueError, match="colour_weak"):
        segment_garment_rgbd(_cloud(z, rgb), rgb, colour_weak=-1)
    with pytest.raises(ValueError, match="min_area"):
        segment_garment_rgbd(_cloud(z, rgb), rgb, min_area=1.5)


def test_components_within():
    mask = np.zeros((6, 8), bool)
    mask[0:2, 0:3] = True  # 6 px, 4 inside
    mask[4:6, 5:8] = True  # 6 px, 2 inside
    outline = np.zeros((6, 8), bool)
    outline[0:2, 0:2] = True
    outline[4:6, 7] = True
    kept = components_within(mask, outline)
    expect = np.zeros((6, 8), bool)
    expect[0:2, 0:3] = True  # whole, its pixels outside the outline included
    np.testing.assert_array_equal(kept, expect)
    assert not components_within(np.zeros((6, 8), bool), outline).any()
    with pytest.raises(ValueError, match="one shape"):
        components_within(mask, outline[:3])


def test_real_frames_against_their_labels(realdata):
    """The labelled real set (data/realdata_labels): garment IoU median >= 0.9, none < 0.75."""
    from clothgrasp_ros.io.dataset import iter_dataset

    labels = pathlib.Path(__file__).resolve().parents[1] / "data" / "realdata_labels"

    ious = {}
    for s in iter_dataset(realdata[0].parent, labels):
        m = segment_garment_rgbd(s.cloud, s.cloud.rgb)
        ious[s.name] = _iou(m, s.mask)
    assert len(ious) == 29
    assert np.median(list(ious.values())) >= 0.9
    assert min(ious.values()) >= 0.75, min(ious.items(), key=lambda kv: kv[1])


def test_components_within_equals_labelling_the_whole_frame():
    """Only the mask's box is labelled: the same components kept as by labelling every pixel."""
    import cv2

    def reference(mask, outline, min_inside=0.5):
        n, ids = cv2.connectedComponents(mask.view(np.uint8), connectivity=8)
        total = np.bincount(ids.ravel(), minlength=n)
        inside = np.bincount(ids[outline], minlength=n)
        keep = inside >= min_inside * np.maximum(total, 1)
        keep[0] = False
        return keep[ids]

    rng = np.random.default_rng(4)
    for r0, r1, c0, c1 in [(5, 30, 8, 40), (0, 48, 0, 64), (40, 48, 0, 10), (20, 21, 30, 31)]:
        mask = np.zeros((48, 64), bool)
        mask[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < 0.55  # many small components
        outline = rng.random((48, 64)) < 0.5
        for frac in (0.0, 0.5, 0.9):
            np.testing.assert_array_equal(
                components_within(mask, outline, frac), reference(mask, outline, frac)
            )


@pytest.mark.parametrize("parallel", [False, True])
def test_an_outline_holding_none_of_the_raised_garment_gives_way_to_it(monkeypatch, parallel):
    """Where the outline keeps no raised patch (it lies elsewhere: the table's depth bands
    taken for a fine check or stripe pattern), the frame's garment is what stands above the
    table and its outline is that too (before, the frame had no garment)."""
    from clothgrasp_ros.perception.pipeline import GraspDetector
    from clothgrasp_ros.perception.scene import prepare
    from clothgrasp_ros.perception.scene.segmentation import segment_garment

    z, rgb, truth = _scene()
    z[truth] -= 0.01  # 13 mm: the whole rectangle stands above the table
    cloud = _cloud(z, rgb)
    det = GraspDetector(parallel=parallel)
    c = det.config
    raised = segment_garment(
        cloud,
        min_height=c.min_height,
        plane=det.prepare(cloud).plane,
        distance=c.table_distance,
        min_area=c.min_garment_area_px,
    )
    assert raised[truth].mean() > 0.99 and _iou(raised, truth) > 0.99

    right = det.prepare(cloud)  # the outline holds the garment
    assert right.outline is not None and _iou(right.outline, truth) > 0.95
    np.testing.assert_array_equal(right.garment, raised)

    wrong = np.zeros((H, W), bool)
    wrong[:, 300:] = True  # a band along the frame's border, away from anything raised
    monkeypatch.setattr(prepare, "outline_of", lambda config, cloud, ransac: wrong.copy())
    f = det.prepare(cloud)
    np.testing.assert_array_equal(f.garment, raised)
    assert f.outline is None
    np.testing.assert_array_equal(f.garment_outline, raised)

    monkeypatch.setattr(
        prepare, "outline_of", lambda config, cloud, ransac: np.zeros((H, W), bool)
    )
    f = det.prepare(cloud)  # no outline at all: the same
    np.testing.assert_array_equal(f.garment, raised)
    assert f.outline is None
