"""Evaluation of frames with nothing to detect: textiles (class none) and hidden key parts."""

import json
import sys

import pytest
from test_evaluation_protocol import make_meta
from test_evaluation_report import _fake_modules

from clothgrasp_ros.evaluation import scoring, tables


def textile_meta():
    meta = make_meta("none", "none", [])
    meta["keypart"] = {"label": "none", "polygon_uv": [], "visible": False}
    return meta


def test_truth_of_textiles_and_hidden_key_parts():
    t = scoring.sample_truth(textile_meta())
    assert (t["class"], t["label"], t["none_kind"], t["keypart_visible"]) == (
        "none",
        "none",
        "textile",
        False,
    )
    h = scoring.sample_truth(make_meta("shirt", "neck_shirt", [(5, 5)], keypart_visible=False))
    assert (h["class"], h["label"], h["keypart_label"], h["none_kind"]) == (
        "shirt",
        "none",
        "neck_shirt",
        "hidden",
    )
    v = scoring.sample_truth(make_meta("pants", "waist", [(5, 5)]))
    assert (v["label"], v["none_kind"]) == ("waist", None)
    with pytest.raises(ValueError, match="'none'"):
        scoring.sample_truth({"class": "none", "keypart": {"label": "waist"}})


def test_score_rejection_is_correct_and_never_eligible():
    rej = scoring.score_sample(textile_meta(), {"label": None, "grasp_points": []})
    assert rej["correct"] is True and rej["eligible"] is False and rej["garment_iou"] is None
    wrong = scoring.score_sample(
        textile_meta(), {"label": "waist", "grasp_points": [{"uv": [1, 2]}], "garment_iou": 0.5}
    )
    assert wrong["correct"] is False and wrong["garment_iou"] == 0.5
    hidden = make_meta("pants", "waist", [(5, 5), (9, 9)], keypart_visible=False)
    rec = scoring.score_sample(hidden, {"label": "waist", "grasp_points": []})
    assert rec["correct"] is False and rec["eligible"] is False


def _records():
    recs = []
    for name, meta, label, iou in (
        ("t1", textile_meta(), None, 0.9),
        ("t2", textile_meta(), "waist", 0.7),
        ("t3", textile_meta(), "neck_tshirt", None),
        ("t4", textile_meta(), None, 0.8),
        ("h1", make_meta("shirt", "neck_shirt", [(5, 5)], keypart_visible=False), None, 0.6),
        ("s1", make_meta("shirt", "neck_shirt", [(5, 5)]), "neck_shirt", 1.0),
    ):
        pts = [{"uv": [5, 5]}] if label else []
        r = scoring.score_sample(meta, {"label": label, "grasp_points": pts, "garment_iou": iou})
        r["name"] = name
        recs.append(r)
    return recs


def test_summary_none_row_rejection_and_segmentation():
    out = scoring.summarize(_records())
    assert out["table1"]["none"] == {"NS": 0.0, "NTS": 20.0, "W": 20.0, "ND": 60.0}
    assert out["counts"]["table1"]["none"] == 5
    assert out["counts"]["textiles"] == 4 and out["counts"]["keypart_hidden"] == 1
    rej = out["rejection"]
    assert rej["textiles"] == {
        "samples": 4,
        "rejected": 2,
        "percent": 50.0,
        "detected_as": {"neck_tshirt": 1, "waist": 1},
    }
    assert rej["hidden"] == {"samples": 1, "rejected": 1, "percent": 100.0, "detected_as": {}}
    assert rej["all"]["samples"] == 5 and rej["all"]["percent"] == 60.0
    seg = out["segmentation"]
    assert seg["samples"] == 5 and seg["median"] == pytest.approx(0.8)
    assert seg["min"] == pytest.approx(0.6) and seg["min_name"] == "h1"
    assert seg["mean"] == pytest.approx((0.9 + 0.7 + 0.8 + 0.6 + 1.0) / 5)
    assert seg["per_sample"] == {"t1": 0.9, "t2": 0.7, "t4": 0.8, "h1": 0.6, "s1": 1.0}
    # Tables 2-3: the one shirt with its key part in view
    assert out["counts"]["table2"]["shirt"]["samples"] == 1
    md = tables.render_markdown(out)
    assert (
        "| none (textile or hidden key part) | 0.0 / n/a | 20.0 / n/a | 20.0 / n/a | 60.0 / n/a | 5 |"
        in md
    )
    assert "| textiles (class none) | 50.0 | 2 / 4 | neck_tshirt 1, waist 1 |" in md
    assert "| 5 | 0.800 | 0.800 | 0.600 | h1 |" in md
    assert "Table 1's none row: 4 textiles" in md
    # without such samples the report has the paper's three tables only
    plain = tables.render_markdown(scoring.summarize(_records()[-1:]))
    assert "none (textile" not in plain and "Rejection" not in plain


def test_evaluate_command_labels_apart_and_bundled_model(tmp_path, monkeypatch):
    from clothgrasp_ros.cli import main

    record = {}
    modules = _fake_modules(record)
    seen = []
    plain_load = modules["clothgrasp_ros.io.dataset"].load_sample

    def load_sample(path, labels=None):  # reads the JSON from the labels folder
        seen.append(labels)
        src = tmp_path / "labels" / (path.rsplit("/", 1)[-1][:-4] + ".pcd")
        return plain_load(str(src))

    modules["clothgrasp_ros.io.dataset"].load_sample = load_sample
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    from clothgrasp_ros.evaluation import protocol  # it imported the real pipeline

    monkeypatch.setattr(
        protocol, "GraspDetector", modules["clothgrasp_ros.perception.pipeline"].GraspDetector
    )
    frames, labels = tmp_path / "frames", tmp_path / "labels"
    frames.mkdir()
    labels.mkdir()
    for name, meta in (
        ("a_towel", textile_meta()),
        ("b_shirt", make_meta("shirt", "neck_shirt", [(10, 20), (40, 20)])),
    ):
        (frames / f"{name}.pcd").write_bytes(b"")
        (labels / f"{name}.json").write_text(json.dumps(meta))
    out_json = tmp_path / "r.json"
    argv = ["evaluate", "--dataset", str(frames), "--labels", str(labels), "--model", "bundled"]
    assert main(argv + ["--json", str(out_json), "--quiet"]) == 0
    res = json.loads(out_json.read_text())
    assert record["model"] is None  # GraspDetector(config) -> the bundled model
    assert res["protocol"]["model"] == "bundled" and res["protocol"]["train_samples"] == 0
    assert res["protocol"]["labels"] == str(labels)
    assert res["counts"]["samples"] == 2 and set(seen) == {str(labels)}
    assert res["rejection"]["textiles"]["rejected"] == 1
    assert res["table1"]["NS"]["NS"] == 100.0
