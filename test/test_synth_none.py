"""Synthetic textiles of class ``none`` and garments with a hidden key part."""

import numpy as np
import pytest

from clothgrasp_ros.io.dataset import validate_meta
from clothgrasp_ros.synth.garments import PART_CODES
from clothgrasp_ros.synth.generator import make_sample, sample_seed
from clothgrasp_ros.synth.plan import sample_plan
from clothgrasp_ros.synth.relief import reflect_fold
from clothgrasp_ros.synth.textiles import TEXTILE_SIZES, make_textile


def test_plan_without_fractions_is_the_round_robin():
    assert sample_plan(5) == [(c, None) for c in ("shirt", "tshirt", "pants", "shirt", "tshirt")]


def test_plan_spreads_textiles_and_hidden_evenly_and_keeps_classes_balanced():
    plan = sample_plan(100, textiles=0.2, hidden=0.16)
    kinds = [k for k, _ in plan]
    assert sum(k in ("towel", "napkin", "blanket") for k in kinds) == 20
    # every fifth sample is a textile, their kinds round-robin
    assert [i for i, k in enumerate(kinds) if k in ("towel", "napkin", "blanket")][:3] == [
        4,
        9,
        14,
    ]
    assert [k for k in kinds if k in ("towel", "napkin", "blanket")][:4] == [
        "towel",
        "napkin",
        "blanket",
        "towel",
    ]
    per_class = {c: kinds.count(c) for c in ("shirt", "tshirt", "pants")}
    assert per_class == {"shirt": 27, "tshirt": 27, "pants": 26}
    hidden = [(k, h) for k, h in plan if h is not None]
    # 0.16 / 0.8 = a fifth of each class: 5 shirts, 5 t-shirts, 5 pants, fold and view in turn
    assert sorted({k for k, _ in hidden}) == ["pants", "shirt", "tshirt"]
    assert len(hidden) == 15
    assert [h for k, h in hidden if k == "shirt"] == ["fold", "view", "fold", "view", "fold"]
    with pytest.raises(ValueError, match="textiles"):
        sample_plan(3, textiles=1.0)
    with pytest.raises(ValueError, match="below 1"):
        sample_plan(3, textiles=0.6, hidden=0.5)


def test_textile_sizes_and_hem():
    rng = np.random.default_rng(0)
    for kind, ((w0, w1), (l0, l1), _, (h0, h1)) in TEXTILE_SIZES.items():
        g = make_textile(kind, rng)
        p = g.params
        assert w0 <= p["width"] <= max(w1, l1) and min(w0, l0) <= p["length"] <= l1
        assert p["width"] <= p["length"]
        assert not g.keypart.any() and g.grasp_xy.shape == (0, 2)
        hem = g.part == PART_CODES["trim"]
        body = g.part == PART_CODES["body"]
        assert hem.any() and body.any()
        # the hem band is thicker than the cloth inside it (towels: than their terry)
        assert np.median(g.height[hem & (g.height > 0.0005)]) > np.median(g.height[body]) - 1e-4
    with pytest.raises(ValueError, match="kind"):
        make_textile("sock", rng)


def test_reflect_fold_of_a_hand_built_square():
    from clothgrasp_ros.synth.garments import Canvas, GarmentRaster

    cv = Canvas(0.0, 0.0, 0.01, (10, 10))  # 10 x 10 cells of 1 cm, x = col * 0.01
    cloth = np.zeros((10, 10), bool)
    cloth[2:8, 2:8] = True
    h = np.where(cloth, 0.002, 0.0).astype(np.float32)
    empty = np.zeros((10, 10), bool)
    part = cloth.astype(np.uint8)
    g = GarmentRaster(
        "towel", cv, cloth.copy(), h, part, empty, empty.copy(), empty.copy(), np.zeros((0, 2))
    )
    covered = np.zeros((10, 10), bool)
    # fold the columns x > 0.055 (cols 6, 7) over the line x = 0.055: they land on cols 5, 4
    info = reflect_fold(g, np.array([1.0, 0.0]), 0.055, covered)
    assert info["moved_fraction"] == pytest.approx(12 / 36)
    assert g.cloth[2:8, 2:6].all() and not g.cloth[:, 6:].any()
    assert covered[2:8, 4:6].all() and covered.sum() == 12
    # two layers where the flap lies, the flap at least 4 mm above the cloth under it
    assert (g.height[2:8, 4:6] >= 0.002 + 0.004 - 1e-6).all()
    assert g.height[2:8, 2:4].max() < 0.004


@pytest.fixture(scope="module")
def none_samples():
    out = []
    for i, (kind, hidden) in enumerate(
        [("napkin", None), ("towel", None), ("shirt", "fold"), ("pants", "view")]
    ):
        out.append(make_sample(kind, sample_seed(21, i), hidden=hidden))
    return out


def test_textiles_are_class_none_without_grasp_points(none_samples):
    for cloud, meta, mask in none_samples[:2]:
        validate_meta(meta)
        assert meta["class"] == "none"
        assert meta["keypart"] == {"label": "none", "polygon_uv": [], "visible": False}
        assert meta["grasp_points"] == []
        assert meta["generator"]["textile"] in ("napkin", "towel")
        assert mask.sum() > 2000 and cloud.valid[mask].mean() > 0.8


def test_hidden_key_parts_keep_the_class(none_samples):
    (_, fold, _), (_, view, vmask) = none_samples[2], none_samples[3]
    for meta, how, cls in ((fold, "fold", "shirt"), (view, "view", "pants")):
        validate_meta(meta)
        assert meta["class"] == cls and meta["keypart"]["visible"] is False
        assert meta["generator"]["hidden"] == how
        assert len(meta["grasp_points"]) == 2
    assert fold["generator"]["keypart_covered_fraction"] >= 0.7
    assert not any(gp["visible"] for gp in fold["grasp_points"])  # under the flap
    assert view["keypart"]["polygon_uv"] == [] and vmask.sum() > 5000
    # out of view: the grasp points at the waist lie outside the image
    assert not any(gp["visible"] for gp in view["grasp_points"])
