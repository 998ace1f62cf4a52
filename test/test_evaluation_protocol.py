"""The evaluation protocol: stratified split, evaluate() with a fake detector."""

import collections
import pickle
import types

import numpy as np
import pytest

from clothgrasp_ros.evaluation import protocol as P


# ---------------------------------------------------------------- fakes (top level: picklable)
def make_meta(garment, label, gt_uv, visible=(True, True), keypart_visible=True):
    return {
        "format": "clothgrasp-sample/1",
        "class": garment,
        "keypart": {
            "label": label,
            "polygon_uv": [[0, 0], [10, 0], [10, 10]],
            "visible": keypart_visible,
        },
        "grasp_points": [
            {"uv": list(uv), "xyz": [0.0, 0.0, 1.0], "visible": v} for uv, v in zip(gt_uv, visible)
        ],
        "camera": {
            "fx": 525.0,
            "fy": 525.0,
            "cx": 319.5,
            "cy": 239.5,
            "width": 640,
            "height": 480,
        },
    }


class FakeSample:
    def __init__(self, name, meta, answer):
        self.name = name
        self.meta = meta
        self.cloud = None
        self.answer = answer  # what the fake detector returns for this sample


class FakeDetector:
    """Returns the answer stored on the sample (a detect-JSON dict)."""

    def __call__(self, sample):
        if sample.answer == "boom":
            raise RuntimeError("detector crashed")
        return sample.answer


class FakeDetection:
    def __init__(self, d):
        self.d = d

    def to_json_dict(self):
        return self.d


def det(label, uvs, contour=()):
    return {
        "label": label,
        "contour_uv": [list(c) for c in contour],
        "grasp_points": [{"uv": list(uv), "xyz": [0, 0, 1], "normal": [0, 0, -1]} for uv in uvs],
    }


FIXTURE_SAMPLES = {}


def fixture_loader(path):
    return FIXTURE_SAMPLES[path]


def toy_samples():
    """Six samples with hand-computable answers."""
    return [
        # shirt, both points found exactly
        FakeSample(
            "s1",
            make_meta("shirt", "neck_shirt", [(100, 100), (200, 100)]),
            det("neck_shirt", [(200, 100), (100, 100)]),
        ),
        # shirt, one point offset by 25 px in u, the other missing
        FakeSample(
            "s2",
            make_meta("shirt", "neck_shirt", [(100, 100), (300, 100)]),
            det("neck_shirt", [(125, 100)]),
        ),
        # t-shirt recognised as shirt: Table 1 only
        FakeSample(
            "t1",
            make_meta("tshirt", "neck_tshirt", [(100, 100), (200, 100)]),
            det("neck_shirt", [(100, 100), (200, 100)]),
        ),
        # t-shirt, no detection
        FakeSample(
            "t2", make_meta("tshirt", "neck_tshirt", [(100, 100), (200, 100)]), det(None, [])
        ),
        # pants, one GT point hidden: matched against the visible one only
        FakeSample(
            "p1",
            make_meta("pants", "waist", [(50, 50), (400, 50)], visible=(False, True)),
            det("waist", [(52, 50), (400, 50)]),
        ),
        # pants with the key part hidden: Table 1's none row (rejected), not in Tables 2-3
        FakeSample(
            "p2",
            make_meta("pants", "waist", [(50, 50), (400, 50)], keypart_visible=False),
            det(None, []),
        ),
    ]


IOU25 = 26 * 51 / (2 * 51 * 51 - 26 * 51)


# ---------------------------------------------------------------- split
def test_split_is_stratified_60_40():
    names = [f"{c}_{i:03d}" for c in ("shirt", "tshirt", "pants") for i in range(100)]
    classes = [n.split("_")[0] for n in names]
    train, test = P.stratified_split(names, classes, 0.6, seed=3)
    assert set(train).isdisjoint(test) and set(train) | set(test) == set(names)
    assert collections.Counter(n.split("_")[0] for n in train) == {
        "shirt": 60,
        "tshirt": 60,
        "pants": 60,
    }
    assert collections.Counter(n.split("_")[0] for n in test) == {
        "shirt": 40,
        "tshirt": 40,
        "pants": 40,
    }


def test_split_is_deterministic_and_order_free():
    names = [f"n{i:02d}" for i in range(30)]
    classes = ["a" if i % 3 else "b" for i in range(30)]
    first = P.stratified_split(names, classes, 0.6, seed=7)
    again = P.stratified_split(names, classes, 0.6, seed=7)
    shuffled = list(zip(names, classes))[::-1]
    reordered = P.stratified_split([n for n, _ in shuffled], [c for _, c in shuffled], 0.6, seed=7)
    assert first == again == reordered
    other = P.stratified_split(names, classes, 0.6, seed=8)
    assert other != first
    assert first[0] == sorted(first[0])


def test_split_rounds_per_class():
    names = ["a1", "a2", "a3", "b1"]
    train, test = P.stratified_split(names, ["a", "a", "a", "b"], 0.6, seed=0)
    # a: floor(1.8 + 0.5) = 2 train; b: floor(0.6 + 0.5) = 1 train
    assert sum(n.startswith("a") for n in train) == 2
    assert "b1" in train and len(test) == 1


def test_split_rejects_bad_arguments():
    with pytest.raises(ValueError, match="same length"):
        P.stratified_split(["a"], [], 0.6)
    with pytest.raises(ValueError, match="unique"):
        P.stratified_split(["a", "a"], ["x", "x"], 0.6)
    with pytest.raises(ValueError, match="train_fraction"):
        P.stratified_split(["a"], ["x"], 1.5)
    with pytest.raises(TypeError, match="train_fraction"):
        P.stratified_split(["a"], ["x"], "0.6")
    with pytest.raises(ValueError, match="seed"):
        P.stratified_split(["a"], ["x"], 0.6, seed=-1)


# ---------------------------------------------------------------- truth parsing
def test_sample_truth_keeps_visible_points_only():
    t = P.sample_truth(make_meta("pants", "waist", [(1, 2), (3, 4)], visible=(False, True)))
    assert t["gt_uv"] == [[3.0, 4.0]] and t["gt_visible"] == [False, True]
    assert t["class"] == "pants" and t["label"] == "waist" and t["keypart_visible"] is True


def test_sample_truth_rejects_bad_meta():
    with pytest.raises(TypeError, match="meta"):
        P.sample_truth([])
    with pytest.raises(ValueError, match="label"):
        P.sample_truth({"class": "shirt", "keypart": {"label": "sleeve"}})
    with pytest.raises(ValueError, match="class"):
        P.sample_truth({"class": "sock", "keypart": {"label": "waist"}})
    with pytest.raises(ValueError, match="uv"):
        P.sample_truth(
            {"class": "pants", "keypart": {"label": "waist"}, "grasp_points": [{"uv": [1]}]}
        )


# ---------------------------------------------------------------- evaluate
def test_evaluate_end_to_end():
    out = P.evaluate(toy_samples(), FakeDetector())
    t1 = out["table1"]
    assert t1["NS"] == {"NS": 100.0, "NTS": 0.0, "W": 0.0, "ND": 0.0}
    assert t1["NTS"] == {"NS": 50.0, "NTS": 0.0, "W": 0.0, "ND": 50.0}
    assert t1["W"] == {"NS": 0.0, "NTS": 0.0, "W": 100.0, "ND": 0.0}

    t2, t3 = out["table2"], out["table3"]
    assert t2["shirt"]["mean_all"] == pytest.approx((1 + 1 + IOU25 + 0) / 4)
    assert t2["shirt"]["mean_best"] == pytest.approx((1 + IOU25) / 2)
    assert t2["pants"] == {"mean_all": pytest.approx(1.0), "mean_best": pytest.approx(1.0)}
    assert t2["tshirt"] == {"mean_all": None, "mean_best": None}
    assert t3["shirt"] == {"one": 50.0, "both": 50.0}
    # p1 has one visible point: counts in "one", not in "both"
    assert t3["pants"] == {"one": 100.0, "both": None}

    c = out["counts"]
    assert c["samples"] == 6
    assert c["table1"] == {"NS": 2, "NTS": 2, "W": 1, "none": 1}
    assert t1["none"] == {"NS": 0.0, "NTS": 0.0, "W": 0.0, "ND": 100.0}  # p2, rejected
    assert c["table2"]["shirt"] == {"samples": 2, "points": 4}
    assert c["table3"]["shirt"] == {"one": 2, "both": 2}
    assert c["table3"]["pants"] == {"one": 1, "both": 0}
    assert c["keypart_hidden"] == 1 and c["errors"] == 0
    assert out["parameters"] == {"box_size": 51, "iou_threshold": 0.5}
    assert set(out["paper"]) >= {"table1", "table2", "table3"}

    recs = {r["name"]: r for r in out["records"]}
    assert [r["name"] for r in out["records"]] == ["s1", "s2", "t1", "t2", "p1", "p2"]
    assert recs["t1"]["eligible"] is False and recs["t1"]["correct"] is False
    assert "mean_iou" in recs["t1"]  # scored anyway, for the worst-failure ranking
    assert recs["s2"]["point_ious"] == pytest.approx([IOU25, 0.0])
    # p1: the hidden GT point (50, 50) is not matched, so the detection (52, 50)
    # near it is ignored and (400, 50) scores against the visible point
    assert recs["p1"]["point_ious"] == [1.0] and recs["p1"]["pairs"] == [[1, 0]]


def test_evaluate_json_contract_keys():
    out = P.evaluate(toy_samples(), FakeDetector(), keep_records=False)
    assert "records" not in out
    assert set(out["table1"]) == {"NS", "NTS", "W", "none"}
    for row in out["table1"].values():
        assert set(row) == {"NS", "NTS", "W", "ND"}
    assert set(out["table2"]) == {"shirt", "tshirt", "pants"}
    for row in out["table2"].values():
        assert set(row) == {"mean_all", "mean_best"}
    for row in out["table3"].values():
        assert set(row) == {"one", "both"}
    import json

    json.dumps(out, allow_nan=False)


def test_evaluate_parallel_equals_serial():
    serial = P.evaluate(toy_samples(), FakeDetector())
    parallel = P.evaluate(toy_samples(), FakeDetector(), jobs=2)
    assert parallel == serial


def test_evaluate_loads_paths_with_loader():
    FIXTURE_SAMPLES.clear()
    paths = []
    for s in toy_samples():
        path = f"/nonexistent/{s.name}.pcd"
        FIXTURE_SAMPLES[path] = s
        paths.append(path)
    out = P.evaluate(paths, FakeDetector(), loader=fixture_loader)
    assert out["table1"] == P.evaluate(toy_samples(), FakeDetector())["table1"]
    assert out["records"][0]["path"] == "/nonexistent/s1.pcd"


def test_evaluate_accepts_detection_objects():
    samples = toy_samples()
    for s in samples:
        s.answer = FakeDetection(s.answer)

    out = P.evaluate(samples, lambda s: s.answer)
    assert out["table1"]["NS"]["NS"] == 100.0


def test_evaluate_errors_raise_or_count_as_no_detection():
    samples = toy_samples()
    samples[0].answer = "boom"
    with pytest.raises(RuntimeError, match="crashed"):
        P.evaluate(samples, FakeDetector())
    out = P.evaluate(samples, FakeDetector(), on_error="record")
    assert out["counts"]["errors"] == 1
    assert out["table1"]["NS"] == {"NS": 50.0, "NTS": 0.0, "W": 0.0, "ND": 50.0}
    assert "crashed" in out["records"][0]["error"]


def test_evaluate_rejects_bad_arguments():
    with pytest.raises(ValueError, match="jobs"):
        P.evaluate([], FakeDetector(), jobs=0)
    with pytest.raises(TypeError, match="detect_fn"):
        P.evaluate([], None)
    with pytest.raises(TypeError, match="picklable"):
        P.evaluate(toy_samples(), lambda s: s.answer, jobs=2)
    with pytest.raises(ValueError, match="label"):
        P.evaluate(
            [FakeSample("x", make_meta("shirt", "neck_shirt", [(0, 0)]), det("collar", []))],
            FakeDetector(),
        )


def test_worst_records_order():
    out = P.evaluate(toy_samples(), FakeDetector())
    worst = P.worst_records(out["records"], 3)
    ious = [r["mean_iou"] for r in worst]
    assert ious == sorted(ious)
    assert worst[0]["name"] == "t2"  # no detection: IoU 0
    assert [r["name"] for r in worst[1:]] == ["s2", "p1"]  # s2: 0.17; then IoU 1.0 ties by name
    # p2 (key part hidden) is not a failure of the method: not ranked
    assert {r["name"] for r in P.worst_records(out["records"], 100)} == {
        "s1",
        "s2",
        "t1",
        "t2",
        "p1",
    }


def test_pipeline_detect_fn_pickles_without_detector():
    fn = P.PipelineDetectFn("/some/model.npz", config={"a": 1}, use_dataset_mask=True)
    fn._detector = object()
    clone = pickle.loads(pickle.dumps(fn))
    assert clone._detector is None
    assert (
        clone.model_path == "/some/model.npz"
        and clone.config == {"a": 1}
        and clone.use_dataset_mask
    )


def test_pipeline_detect_fn_passes_mask(monkeypatch):
    calls = []

    mask = np.zeros((2, 3), bool)
    mask[0] = True  # 3 pixels, 2 of them in the detection's garment

    class Det:
        def detect(self, cloud, garment_mask=None):
            calls.append((cloud, garment_mask))
            d = FakeDetection({"label": None, "grasp_points": []})
            d.garment = np.array([[1, 1, 0], [0, 0, 0]], bool)
            return d

    fn = P.PipelineDetectFn(None, use_dataset_mask=True)
    fn._detector = Det()
    sample = types.SimpleNamespace(name="x", cloud="CLOUD", mask=mask, meta={})
    assert fn(sample) == {"label": None, "grasp_points": [], "garment_iou": 2 / 3}
    assert len(calls) == 1 and calls[0][0] == "CLOUD" and calls[0][1] is mask
    with pytest.raises(ValueError, match="mask"):
        fn(types.SimpleNamespace(name="y", cloud="CLOUD", mask=None))
