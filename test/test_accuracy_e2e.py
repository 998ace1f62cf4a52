"""A tiny end-to-end evaluation on a few synthetic samples: synth -> train split -> detect -> Tables 1-3."""

import json

import pytest

from clothgrasp_ros.cli import main
from clothgrasp_ros.synth.generator import generate_dataset


@pytest.mark.timeout(120)
def test_evaluate_end_to_end_on_synthetic_samples(tmp_path):
    data = tmp_path / "data"
    generate_dataset(str(data), count=9, seed=7)
    out = tmp_path / "r.json"
    rc = main(
        [
            "evaluate",
            "--dataset",
            str(data),
            "--train-split",
            "0.67",
            "--seed",
            "0",
            "--json",
            str(out),
            "--quiet",
            "-p",
            "keypart_detector:=paper",  # the paper's protocol: its k-NN model trained on 6
        ]
    )
    assert rc == 0
    res = json.loads(out.read_text())
    counts = res["counts"]
    assert counts["samples"] == 3 and counts["errors"] == 0  # 3 per class, 2 train + 1 test each
    for row, cells in res["table1"].items():
        if counts["table1"].get(row):
            assert abs(sum(cells.values()) - 100.0) < 1e-6
    for g, cells in res["table2"].items():
        for v in cells.values():
            assert v is None or 0.0 <= v <= 1.0
    for rec in res["records"]:
        assert rec["pred_label"] in (None, "neck_shirt", "neck_tshirt", "waist")
        if rec["pred_label"] is not None:
            assert len(rec["det_uv"]) in (0, 2)


def test_bundled_model_matches_the_default_descriptor():
    from clothgrasp_ros.perception.config import GraspDetectorConfig
    from clothgrasp_ros.perception.pipeline import GraspDetector

    paper = GraspDetectorConfig(keypart_detector="paper")
    assert GraspDetector(paper).model.n_features == 329  # vfh (308) + 5 shape + 16 context
    for other in ("vfh", "vfh+shape"):
        with pytest.raises(ValueError, match="descriptor"):
            GraspDetector(paper.replace(descriptor=other)).model


def test_sample_examples_caps_negatives_and_seeds_positives(tmp_path):
    from clothgrasp_ros.io.dataset import iter_dataset
    from clothgrasp_ros.perception.keypart.paper.training import sample_examples
    from clothgrasp_ros.perception.pipeline import GraspDetector

    generate_dataset(str(tmp_path / "d"), count=1, seed=3)  # one shirt
    sample = next(iter_dataset(str(tmp_path / "d")))
    from clothgrasp_ros.perception.config import GraspDetectorConfig

    det = GraspDetector(GraspDetectorConfig(keypart_detector="paper"))
    label = sample.meta["keypart"]["label"]
    counts = {}
    for cap in (0, 1, 2, None):
        descs, labels = sample_examples(det, sample, max_negatives=cap)
        if cap is not None:
            assert labels.count("none") <= cap
        assert labels[0] == label  # the seed at the polygon's centre comes first
        assert all(d.shape == (329,) for d in descs)
        counts[cap] = (labels.count(label), labels.count("none"))
    assert len({c[0] for c in counts.values()}) == 1  # the cap touches negatives only
    assert counts[None][1] >= counts[2][1] >= counts[1][1] >= counts[0][1] == 0
    _, l_j = sample_examples(det, sample, max_negatives=0, jitter_px=8)
    assert l_j.count(label) > counts[0][0]  # jittered seeds on the key part add positives
