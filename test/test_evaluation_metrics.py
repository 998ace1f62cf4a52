"""Metrics of the paper's Tables 1-3: box IoU, optimal matching, recall, confusion."""

import itertools

import numpy as np
import pytest

from clothgrasp_ros.evaluation import metrics as M


def brute_iou(p, q, size=51):
    """IoU by counting pixels of the two box sets (the definition)."""
    h = size // 2
    pu, pv = (int(np.floor(x + 0.5)) for x in p)
    qu, qv = (int(np.floor(x + 0.5)) for x in q)
    a = {(u, v) for u in range(pu - h, pu - h + size) for v in range(pv - h, pv - h + size)}
    b = {(u, v) for u in range(qu - h, qu - h + size) for v in range(qv - h, qv - h + size)}
    return len(a & b) / len(a | b)


# ---------------------------------------------------------------- box_iou
def test_identical_points_give_one():
    assert M.box_iou((100, 200), (100, 200)) == 1.0


@pytest.mark.parametrize("offset", [(51, 0), (0, 51), (-51, 0), (60, 3), (51, 51)])
def test_points_a_box_apart_give_zero(offset):
    assert M.box_iou((300, 200), (300 + offset[0], 200 + offset[1])) == 0.0


def test_offset_25_in_u():
    expected = 26 * 51 / (2 * 51 * 51 - 26 * 51)
    assert M.box_iou((10, 10), (35, 10)) == pytest.approx(expected, abs=1e-15)
    assert M.box_iou((35, 10), (10, 10)) == pytest.approx(expected, abs=1e-15)


def test_offset_50_in_u_keeps_one_column():
    assert M.box_iou((0, 0), (50, 0)) == pytest.approx(51 / (2 * 51 * 51 - 51), abs=1e-15)


def test_diagonal_offset():
    # 41 x 46 overlap
    inter = 41 * 46
    assert M.box_iou((0, 0), (10, 5)) == pytest.approx(inter / (2 * 51 * 51 - inter), abs=1e-15)


def test_float_points_round_half_up():
    assert M.box_iou((10.4, 10.0), (10.0, 10.0)) == 1.0
    # 10.5 rounds to 11: one pixel offset
    assert M.box_iou((10.5, 10.0), (10.0, 10.0)) == pytest.approx(
        50 * 51 / (2 * 51 * 51 - 50 * 51)
    )
    assert np.array_equal(M.round_uv([[-0.5, 2.5], [1.49, -1.51]]), [[0, 3], [1, -2]])


def test_box_iou_matches_pixel_counting_random():
    rng = np.random.default_rng(5)
    for _ in range(40):
        p = rng.uniform(0, 80, 2)
        q = p + rng.uniform(-60, 60, 2)
        size = int(rng.choice([1, 3, 11, 51]))
        assert M.box_iou(p, q, size) == pytest.approx(brute_iou(p, q, size), abs=1e-12)


def test_even_size_box():
    # size 4: pixels [u-2, u+1]; offset 1 -> 3 x 4 overlap
    assert M.box_iou((0, 0), (1, 0), size=4) == pytest.approx(12 / (32 - 12))


@pytest.mark.parametrize("bad", [0, -3])
def test_box_iou_rejects_bad_size(bad):
    with pytest.raises(ValueError, match="size"):
        M.box_iou((0, 0), (0, 0), size=bad)


def test_box_iou_rejects_bad_inputs():
    with pytest.raises(TypeError, match="size"):
        M.box_iou((0, 0), (0, 0), size=51.0)
    with pytest.raises(ValueError, match="p_uv"):
        M.box_iou((0, 0, 0), (0, 0))
    with pytest.raises(ValueError, match="q_uv"):
        M.box_iou((0, 0), (np.nan, 0))


# ---------------------------------------------------------------- matching
def test_matching_beats_greedy():
    # Greedy takes the best pair B-X (IoU 41/61) and is left with A-Y (IoU 0);
    # the optimum A-X + B-Y has the larger total 31/71 + 26/76.
    detected = [[0, 0], [30, 0]]  # A, B
    truth = [[20, 0], [55, 0]]  # X, Y
    pairs, ious = M.match_points(detected, truth)
    assert pairs.tolist() == [[0, 0], [1, 1]]
    assert ious == pytest.approx([31 / 71, 26 / 76])
    greedy_total = 41 / 61 + 0.0
    assert ious.sum() > greedy_total


def test_matching_is_optimal_over_permutations():
    rng = np.random.default_rng(11)
    for _ in range(30):
        n, m = (int(x) for x in rng.integers(1, 4, 2))
        det = rng.uniform(0, 100, (n, 2))
        gt = rng.uniform(0, 100, (m, 2))
        pairs, ious = M.match_points(det, gt)
        assert len(pairs) == min(n, m)
        full = M.iou_matrix(det, gt)
        best = 0.0
        if n <= m:
            for perm in itertools.permutations(range(m), n):
                best = max(best, sum(full[i, j] for i, j in enumerate(perm)))
        else:
            for perm in itertools.permutations(range(n), m):
                best = max(best, sum(full[i, j] for j, i in enumerate(perm)))
        assert ious.sum() == pytest.approx(best, abs=1e-12)
        assert np.allclose(ious, full[pairs[:, 0], pairs[:, 1]])


def test_matching_empty_sides():
    pairs, ious = M.match_points(np.zeros((0, 2)), [[1, 2]])
    assert pairs.shape == (0, 2) and ious.shape == (0,)
    pairs, ious = M.match_points([[1, 2]], [])
    assert pairs.shape == (0, 2)


def test_matching_rejects_bad_shape():
    with pytest.raises(ValueError, match="detected_uv"):
        M.match_points([[1, 2, 3]], [[1, 2]])


# ---------------------------------------------------------------- per-sample scores
def test_scores_both_found():
    s = M.grasp_point_scores([[100, 10], [10, 10]], [[10, 10], [110, 10]])
    iou10 = 41 * 51 / (2 * 51 * 51 - 41 * 51)
    assert s["point_ious"] == pytest.approx([1.0, iou10])
    assert s["mean_iou"] == pytest.approx((1 + iou10) / 2)
    assert s["best_iou"] == 1.0
    assert s["one"] is True and s["both"] is True
    assert s["pairs"] == [[1, 0], [0, 1]]


def test_scores_one_found_other_missing():
    # only one detected point: the second truth point scores 0
    s = M.grasp_point_scores([[10, 10]], [[10, 10], [300, 300]])
    assert s["point_ious"] == [1.0, 0.0]
    assert s["mean_iou"] == 0.5
    assert s["one"] is True and s["both"] is False


def test_scores_threshold_is_strict():
    # offset 17 in u: IoU = 34*51 / (2*51*51 - 34*51) = 0.5 exactly -> not found
    assert M.box_iou((0, 0), (17, 0)) == pytest.approx(0.5, abs=1e-15)
    s = M.grasp_point_scores([[17, 0]], [[0, 0]])
    assert s["one"] is False
    s = M.grasp_point_scores([[16, 0]], [[0, 0]])
    assert s["one"] is True


def test_scores_single_visible_point_has_no_both():
    s = M.grasp_point_scores([[0, 0], [200, 0]], [[0, 0]])
    assert s["point_ious"] == [1.0]
    assert s["both"] is None and s["one"] is True


def test_scores_no_detection():
    s = M.grasp_point_scores(np.zeros((0, 2)), [[0, 0], [100, 0]])
    assert s["point_ious"] == [0.0, 0.0]
    assert s["best_iou"] == 0.0 and s["one"] is False and s["both"] is False


def test_scores_reject_no_truth_and_bad_threshold():
    with pytest.raises(ValueError, match="truth_uv"):
        M.grasp_point_scores([[0, 0]], np.zeros((0, 2)))
    with pytest.raises(ValueError, match="threshold"):
        M.grasp_point_scores([[0, 0]], [[0, 0]], threshold=1.5)


# ---------------------------------------------------------------- confusion
def test_confusion_percentages():
    true = ["neck_shirt"] * 4 + ["neck_tshirt"] * 2 + ["waist"] * 5
    pred = [
        "neck_shirt",
        "neck_shirt",
        "neck_tshirt",
        None,
        "neck_tshirt",
        "none",
        "waist",
        "waist",
        "waist",
        "waist",
        "neck_shirt",
    ]
    counts, pct = M.confusion_matrix(true, pred)
    assert counts == {
        "NS": {"NS": 2, "NTS": 1, "W": 0, "ND": 1},
        "NTS": {"NS": 0, "NTS": 1, "W": 0, "ND": 1},
        "W": {"NS": 1, "NTS": 0, "W": 4, "ND": 0},
        "none": {"NS": 0, "NTS": 0, "W": 0, "ND": 0},  # no textile or hidden key part here
    }
    assert pct["none"] == {"NS": None, "NTS": None, "W": None, "ND": None}
    assert pct["NS"] == {"NS": 50.0, "NTS": 25.0, "W": 0.0, "ND": 25.0}
    assert pct["NTS"] == {"NS": 0.0, "NTS": 50.0, "W": 0.0, "ND": 50.0}
    assert pct["W"] == {"NS": 20.0, "NTS": 0.0, "W": 80.0, "ND": 0.0}


def test_confusion_empty_row_is_none():
    _, pct = M.confusion_matrix(["waist"], ["waist"])
    assert pct["NS"] == {"NS": None, "NTS": None, "W": None, "ND": None}
    assert pct["W"]["W"] == 100.0


def test_confusion_none_row_counts_rejections():
    counts, pct = M.confusion_matrix(
        ["none", "none", "none", "none", "waist"], [None, "none", "waist", "neck_shirt", None]
    )
    assert counts["none"] == {"NS": 1, "NTS": 0, "W": 1, "ND": 2}
    assert pct["none"] == {"NS": 25.0, "NTS": 0.0, "W": 25.0, "ND": 50.0}
    assert counts["W"] == {"NS": 0, "NTS": 0, "W": 0, "ND": 1}


def test_mask_iou_exact():
    a = np.zeros((4, 5), bool)
    b = np.zeros((4, 5), bool)
    a[0:2, 0:3] = True  # 6 pixels
    b[1:3, 1:4] = True  # 6 pixels, 2 shared
    assert M.mask_iou(a, b) == pytest.approx(2 / 10)
    assert M.mask_iou(a, a) == 1.0
    assert M.mask_iou(np.zeros((2, 2)), np.zeros((2, 2))) == 1.0
    with pytest.raises(ValueError, match="shape"):
        M.mask_iou(a, b[:3])


def test_confusion_rejects_bad_labels():
    with pytest.raises(ValueError, match="same length"):
        M.confusion_matrix(["waist"], [])
    with pytest.raises(ValueError, match="true_labels"):
        M.confusion_matrix([None], ["waist"])
    with pytest.raises(ValueError, match="label"):
        M.confusion_matrix(["waist"], ["sleeve"])


# ---------------------------------------------------------------- aggregation
def test_aggregate_pools_points_and_averages_best():
    recs = [
        {"class": "shirt", "point_ious": [1.0, 0.2], "best_iou": 1.0, "one": True, "both": False},
        {"class": "shirt", "point_ious": [0.6], "best_iou": 0.6, "one": True, "both": None},
        {"class": "pants", "point_ious": [0.0, 0.0], "best_iou": 0.0, "one": False, "both": False},
    ]
    t2, t3, counts = M.aggregate_grasp_scores(recs)
    assert t2["shirt"]["mean_all"] == pytest.approx(1.8 / 3)
    assert t2["shirt"]["mean_best"] == pytest.approx(0.8)
    assert t3["shirt"] == {"one": 100.0, "both": 0.0}
    assert t3["pants"] == {"one": 0.0, "both": 0.0}
    assert t2["tshirt"] == {"mean_all": None, "mean_best": None}
    assert t3["tshirt"] == {"one": None, "both": None}
    assert counts["shirt"] == {"samples": 2, "points": 3, "both_samples": 1}


def test_aggregate_rejects_unknown_class():
    with pytest.raises(ValueError, match="class"):
        M.aggregate_grasp_scores(
            [{"class": "sock", "point_ious": [1.0], "best_iou": 1.0, "one": True}]
        )
