"""Localisation of the key part: the detected region within 5 cm of the labelled one."""

import types

import numpy as np
import pytest
from test_evaluation_protocol import FakeDetection, make_meta

from clothgrasp_ros.evaluation import metrics, scoring, tables
from clothgrasp_ros.evaluation import protocol as P


def plane(h=20, w=30, step=0.01):
    """A plane at z = 1 m, x = col * step, y = row * step (metres)."""
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    return np.dstack([cols * step, rows * step, np.ones_like(rows)])


def test_keypart_distance_exact_on_a_plane():
    xyz = plane()
    region = np.zeros((20, 30), bool)
    region[1:4, 1:4] = True  # centroid (row 2, col 2): x = 0.02, y = 0.02
    truth = np.zeros((20, 30), bool)
    truth[:, 10] = True  # nearest truth point (row 2, col 10): 8 columns away
    assert metrics.keypart_distance(xyz, region, truth) == pytest.approx(0.08, abs=1e-12)
    # on the label: 0
    truth[2, 2] = True
    assert metrics.keypart_distance(xyz, region, truth) == pytest.approx(0.0, abs=1e-12)
    # in depth too: the label 3 cm below the centroid
    xyz2 = xyz.copy()
    xyz2[5, 2, 2] = 1.03
    t2 = np.zeros((20, 30), bool)
    t2[5, 2] = True
    assert metrics.keypart_distance(xyz2, region, t2) == pytest.approx(
        np.hypot(0.03, 0.03), abs=1e-12
    )


def test_keypart_distance_ignores_points_without_depth():
    xyz = plane()
    region = np.zeros((20, 30), bool)
    region[1:4, 1:4] = True
    xyz[1:4, 3] = np.nan  # the right column has no depth: centroid moves to col 1.5
    truth = np.zeros((20, 30), bool)
    truth[2, 10] = True
    assert metrics.keypart_distance(xyz, region, truth) == pytest.approx(0.085, abs=1e-12)
    xyz[:, 10] = np.nan
    assert metrics.keypart_distance(xyz, region, truth) is None
    assert metrics.keypart_distance(xyz, np.zeros((20, 30), bool), truth) is None


def test_keypart_distance_checks_shapes():
    with pytest.raises(ValueError, match="xyz"):
        metrics.keypart_distance(np.zeros((4, 4)), np.zeros((4, 4), bool), np.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="truth"):
        metrics.keypart_distance(plane(), np.zeros((20, 30), bool), np.zeros((3, 3), bool))


def _rec(garment, label, pred, dist, visible=True):
    meta = make_meta(garment, label, [(5, 5)], keypart_visible=visible)
    return scoring.score_sample(
        meta, {"label": pred, "grasp_points": [], "keypart_distance_m": dist}
    )


def test_located_needs_the_right_label_and_place():
    ok = _rec("shirt", "neck_shirt", "neck_shirt", 0.02)
    assert ok["located"] and ok["located_any_label"] and ok["keypart_distance_m"] == 0.02
    edge = _rec("shirt", "neck_shirt", "neck_shirt", metrics.LOCATE_DISTANCE_M)
    assert edge["located"]
    far = _rec("shirt", "neck_shirt", "neck_shirt", 0.0501)
    assert not far["located"] and not far["located_any_label"]
    other = _rec("shirt", "neck_shirt", "neck_tshirt", 0.01)
    assert not other["located"] and other["located_any_label"]
    missing = _rec("pants", "waist", None, None)
    assert not missing["located"] and not missing["located_any_label"]
    hidden = _rec("pants", "waist", "waist", 0.01, visible=False)
    assert hidden["keypart_distance_m"] is None and not hidden["located_any_label"]
    with pytest.raises(TypeError, match="keypart_distance_m"):
        _rec("pants", "waist", "waist", "near")


def test_localisation_summary_and_table():
    recs = [
        _rec("shirt", "neck_shirt", "neck_shirt", 0.01),
        _rec("shirt", "neck_shirt", "neck_tshirt", 0.01),
        _rec("shirt", "neck_shirt", "neck_shirt", 0.30),
        _rec("pants", "waist", "waist", 0.04),
        _rec("pants", "waist", "waist", 0.04, visible=False),  # hidden: not counted
        scoring.score_sample(
            {**make_meta("none", "none", []), "keypart": {"label": "none", "visible": False}},
            {"label": "waist", "grasp_points": []},
        ),
    ]
    loc = scoring.localisation_summary(recs)
    assert loc["distance_m"] == 0.05
    assert loc["rows"]["NS"] == {
        "samples": 3,
        "located": 1,
        "located_any_label": 2,
        "percent": pytest.approx(100 / 3),
    }
    assert loc["rows"]["NTS"] == {
        "samples": 0,
        "located": 0,
        "located_any_label": 0,
        "percent": None,
    }
    assert loc["rows"]["W"]["located"] == 1 and loc["rows"]["all"]["samples"] == 4
    assert loc["rows"]["all"]["located"] == 2
    md = tables.render_markdown(scoring.summarize(recs))
    assert "Localisation. Visible key parts recognised within 5 cm" in md
    assert "| NS (neck shirt) | 33.3 | 1 / 3 | 2 / 3 |" in md
    assert "| all | 50.0 | 2 / 4 | 3 / 4 |" in md


def test_pipeline_detect_fn_measures_the_distance():
    xyz = plane()
    region = np.zeros((20, 30), bool)
    region[1:4, 1:4] = True

    class Det:
        def detect(self, cloud, garment_mask=None):
            d = FakeDetection({"label": "waist", "grasp_points": []})
            d.garment = region
            d.keypart = types.SimpleNamespace(label="waist", mask=region)
            return d

    fn = P.PipelineDetectFn(None)
    fn._detector = Det()
    meta = make_meta("pants", "waist", [(5, 5)])
    # polygon over columns 10-12, rows 0-19 (u, v): nearest point 8 columns away
    meta["keypart"]["polygon_uv"] = [[10, 0], [12, 0], [12, 19], [10, 19]]
    sample = types.SimpleNamespace(name="x", cloud=types.SimpleNamespace(xyz=xyz), meta=meta)
    out = fn(sample)
    assert out["keypart_distance_m"] == pytest.approx(0.08, abs=1e-12)
    meta["keypart"]["visible"] = False
    assert "keypart_distance_m" not in fn(sample)
