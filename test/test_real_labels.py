"""The labels of the real frames (data/realdata_labels) and what the detector does on them."""

import json
import pathlib

import cv2
import numpy as np
import pytest

from clothgrasp_ros.io.dataset import iter_dataset, validate_meta

LABELS = pathlib.Path(__file__).resolve().parents[1] / "data" / "realdata_labels"
NAMES = sorted(p.stem for p in LABELS.glob("*.json"))


def test_every_label_is_valid_without_the_frames():
    """Runs in a user's clone too: the JSON validate, every mask is a 640 x 480 0/255 PNG."""
    assert len(NAMES) == 29
    classes = {}
    for name in NAMES:
        meta = json.loads((LABELS / f"{name}.json").read_text())
        validate_meta(meta, name)
        classes[meta["class"]] = classes.get(meta["class"], 0) + 1
        mask = cv2.imread(str(LABELS / f"{name}_mask.png"), cv2.IMREAD_GRAYSCALE)
        assert mask.shape == (480, 640) and set(np.unique(mask)) <= {0, 255}
        assert 0.02 < (mask > 0).mean() < 0.8, name
        # a labelled grasp point lies on the labelled garment
        for gp in meta["grasp_points"]:
            u, v = (int(round(c)) for c in gp["uv"])
            assert mask[v, u] == 255, (name, gp["uv"])
    assert classes == {"none": 15, "shirt": 10, "tshirt": 4}


@pytest.fixture(scope="module")
def detections(realdata):
    from clothgrasp_ros.perception.pipeline import GraspDetector

    det = GraspDetector()
    return [(s, det.detect(s.cloud)) for s in iter_dataset(realdata[0].parent, LABELS)]


def test_grasp_points_lie_on_the_garment_away_from_the_border(detections):
    """Never off the detector's garment outline nor within 10 px of the image border; on a
    garment (not a textile, whose right answer is no detection) within 2 px of the labelled
    mask (the outline and the hand-made mask differ by a pixel or two along the edge)."""
    import cv2

    n = 0
    for s, d in detections:
        outside = cv2.distanceTransform((~s.mask).view(np.uint8), cv2.DIST_L2, 5)
        for u, v in (p["uv"] for p in d.to_json_dict()["grasp_points"]):
            n += 1
            r, c = int(round(v)), int(round(u))
            assert 10 <= r < 470 and 10 <= c < 630, (s.name, u, v)
            assert d.garment[r, c], (s.name, u, v)
            if s.meta["class"] != "none":
                assert outside[r, c] <= 2.0, (s.name, u, v, float(outside[r, c]))
    assert n > 0  # the check is not vacuous
