"""Tables (Markdown / text), figures and the ``clothgrasp evaluate`` command."""

import json
import os
import sys
import types

import numpy as np
import pytest
from test_evaluation_protocol import FakeDetector, toy_samples

from clothgrasp_ros.evaluation import figures, paper, protocol, tables

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def numbered_paper():
    """A paper dict with distinct made-up numbers (test data, not the paper's)."""
    p = paper.paper_values()
    for i, row in enumerate(p["table1"]):
        for j, col in enumerate(p["table1"][row]):
            p["table1"][row][col] = 10.0 * i + j + 0.3
    for i, g in enumerate(p["table2"]):
        p["table2"][g] = {"mean_all": 0.101 + i / 10, "mean_best": 0.202 + i / 10}
        p["table3"][g] = {"one": 61.5 + i, "both": 41.5 + i}
    p["note"] = ""
    return p


@pytest.fixture(scope="module")
def result():
    return protocol.evaluate(toy_samples(), FakeDetector())


# ---------------------------------------------------------------- paper values
def test_paper_values_layout_and_status():
    p = paper.paper_values()
    assert set(p["table1"]) == {"NS", "NTS", "W"}
    assert all(set(r) == {"NS", "NTS", "W", "ND"} for r in p["table1"].values())
    assert set(p["table2"]) == set(p["table3"]) == {"shirt", "tshirt", "pants"}
    values = [v for r in p["table1"].values() for v in r.values()]
    values += [v for t in ("table2", "table3") for r in p[t].values() for v in r.values()]
    # either every value was found (and the flag says so) or the missing ones are None
    assert paper.PAPER_VALUES_FOUND and all(isinstance(v, float) for v in values)
    assert "1706.06694" in p["citation"]
    p["table1"]["NS"]["NS"] = -1.0
    assert paper.paper_values()["table1"]["NS"]["NS"] != -1.0  # a deep copy


def test_paper_values_are_the_published_ones():
    """The package's copy equals the paper's figures kept in the project's shared/paper/results.json."""
    import pathlib

    src = pathlib.Path(__file__).resolve().parents[2] / "shared" / "paper" / "results.json"
    if not src.is_file():
        pytest.skip(
            f"{src} not found (it lives in the project's shared/ folder, not in a user's clone)"
        )
    published = json.loads(src.read_text())
    p = paper.paper_values()
    assert p["table1"] == {
        r: {c: float(v) for c, v in row.items()} for r, row in published["table1_percent"].items()
    }
    assert p["table2"] == published["table2_iou"]
    assert p["table3"] == {
        g: {k: float(v) for k, v in row.items()}
        for g, row in published["table3_recall_percent"].items()
    }


# ---------------------------------------------------------------- tables
def test_markdown_shows_ours_and_paper_values(result):
    md = tables.render_markdown(result, numbered_paper())
    assert "| NS (neck shirt) | 100.0 / 0.3 | 0.0 / 1.3 | 0.0 / 2.3 | 0.0 / 3.3 | 2 |" in md
    assert "| NTS (neck t-shirt) | 50.0 / 10.3 | 0.0 / 11.3 | 0.0 / 12.3 | 50.0 / 13.3 | 2 |" in md
    assert "| W (waist) | 0.0 / 20.3 | 0.0 / 21.3 | 100.0 / 22.3 | 0.0 / 23.3 | 1 |" in md
    iou25 = 26 * 51 / (2 * 51 * 51 - 26 * 51)
    mean_all = (2 + iou25) / 4
    assert f"| Shirt | {mean_all:.3f} / 0.101 | {(1 + iou25) / 2:.3f} / 0.202 | 2 | 4 |" in md
    assert "| Pants | 100.0 / 63.5 | - / 43.5 | 1 | 0 |" in md
    assert "| T-shirt | - / 0.201 | - / 0.302 | 0 | 0 |" in md
    # the paper's three tables, the rejection of p2 (key part hidden, Table 1's none row) and
    # the localisation of the visible key parts (none found: the records have no distance)
    assert md.count("|---|") == 5
    assert "| all | 0.0 | 0 / 5 | 0 / 5 |" in md
    assert (
        "| none (textile or hidden key part) | 0.0 / n/a | 0.0 / n/a | 0.0 / n/a | 100.0 / n/a | 1 |"
        in md
    )


def test_markdown_marks_missing_paper_values(result):
    p = paper.paper_values()
    p["table1"]["W"]["W"] = None
    p["note"] = "paper values not found in the stored copies"
    md = tables.render_markdown(result, p)
    assert "100.0 / n/a" in md
    assert "n/a: paper values not found in the stored copies" in md


def test_markdown_default_uses_result_paper(result):
    assert tables.render_markdown(result) == tables.render_markdown(result, result["paper"])


def test_text_tables_are_aligned(result):
    text = tables.render_text(result, numbered_paper())
    lines = text.splitlines()
    assert lines[0].startswith("Table 1.")
    t1 = lines[1:5]
    assert len({len(line) for line in t1}) == 1
    assert "100.0 / 0.3" in text and "1 point" in text


def test_tables_reject_bad_result():
    with pytest.raises(TypeError, match="result"):
        tables.render_markdown([])
    with pytest.raises(ValueError, match="table2"):
        tables.render_markdown({"table1": {}, "table3": {}})


# ---------------------------------------------------------------- figures
def test_confusion_figure_png(tmp_path, result):
    path = figures.confusion_figure(result, tmp_path / "sub" / "confusion.png", numbered_paper())
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG_MAGIC
    with pytest.raises(ValueError, match="table1"):
        figures.confusion_figure({}, tmp_path / "x.png")


def test_worst_failures_figure_uses_five_lowest(tmp_path):
    samples = toy_samples() * 2
    for i, s in enumerate(samples):
        s.name = f"{s.name}_{i}"
    out = protocol.evaluate(samples, FakeDetector())
    seen = []

    def arrays(rec):
        seen.append(rec["name"])
        h, w = 120, 480
        return {
            "rgb": np.zeros((h, w, 3), np.uint8),
            "depth": np.ones((h, w), np.float32),
            "vesselness": np.zeros((h, w)),
            "candidates_uv": [[10, 10]],
        }

    path = figures.worst_failures_figure(out["records"], arrays, tmp_path / "worst.png")
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG_MAGIC
    assert seen == [r["name"] for r in protocol.worst_records(out["records"], 5)]
    assert len(seen) == 5
    assert figures.worst_failures_figure([], arrays, tmp_path / "none.png") is None


def test_detection_figure_with_pipeline_like_detection(tmp_path):
    h, w = 60, 80
    cloud = types.SimpleNamespace(
        rgb=np.full((h, w, 3), 128, np.uint8), depth=np.full((h, w), 0.8, np.float32)
    )
    det = types.SimpleNamespace(
        label="waist",
        wrinkles=types.SimpleNamespace(
            vesselness=np.random.default_rng(0).random((h, w)), rc=np.array([[5, 6]])
        ),
        contour_uv=np.array([[10.0, 10.0], [30.0, 10.0], [30.0, 30.0]]),
        grasp_uv=np.array([[12, 12], [28, 12]]),
    )
    arrays = figures.detection_arrays(cloud, det)
    assert np.array_equal(arrays["candidates_uv"], [[6, 5]])  # rc -> uv
    path = figures.detection_figure(cloud, det, tmp_path / "det.png", title="frame")
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG_MAGIC


# ---------------------------------------------------------------- command
class _FakeModel:
    def save(self, path):
        with open(path, "w") as fh:
            fh.write("fake")


def _fake_modules(record):
    """Stand-ins for io.dataset, perception.pipeline and the key-part detector seam."""
    dataset = types.ModuleType("clothgrasp_ros.io.dataset")

    def load_sample(path):
        with open(os.path.splitext(path)[0] + ".json") as fh:
            meta = json.load(fh)
        cloud = types.SimpleNamespace(
            rgb=np.zeros((48, 64, 3), np.uint8), depth=np.ones((48, 64), np.float32), meta=meta
        )
        return types.SimpleNamespace(
            name=os.path.splitext(os.path.basename(path))[0],
            cloud=cloud,
            meta=meta,
            mask=None,
            pcd_path=path,
        )

    dataset.load_sample = load_sample

    pipeline = types.ModuleType("clothgrasp_ros.perception.pipeline")

    class Detection:
        def __init__(self, d):
            self.d = d
            self.label = d["label"]

        def to_json_dict(self):
            return self.d

    class GraspDetector:
        def __init__(self, config=None, model=None):
            record["model"] = model

        def detect(self, cloud, garment_mask=None):
            meta = cloud.meta
            pts = [
                {"uv": gp["uv"], "xyz": gp["xyz"], "normal": [0, 0, -1]}
                for gp in meta["grasp_points"]
            ]
            return Detection(
                {"label": meta["keypart"]["label"], "contour_uv": [], "grasp_points": pts}
            )

    pipeline.GraspDetector = GraspDetector

    keypart = types.ModuleType("clothgrasp_ros.perception.keypart.detector")

    def train(samples, config=None, *, loader, jobs=1, progress=False):
        samples = list(samples)
        record["train"] = sorted(s.name for s in samples)
        record["train_cloud_ok"] = all(s.cloud is not None for s in samples)
        return _FakeModel()

    def detector_trainer(name):
        record["detector"] = name
        return train

    keypart.detector_trainer = detector_trainer
    return {
        "clothgrasp_ros.io.dataset": dataset,
        "clothgrasp_ros.perception.pipeline": pipeline,
        "clothgrasp_ros.perception.keypart.detector": keypart,
    }


def _write_dataset(folder, per_class=5):
    from test_evaluation_protocol import make_meta

    for garment, label in (("shirt", "neck_shirt"), ("tshirt", "neck_tshirt"), ("pants", "waist")):
        for i in range(per_class):
            name = f"{garment}_{i:02d}"
            (folder / f"{name}.pcd").write_bytes(b"")
            (folder / f"{name}.json").write_text(
                json.dumps(make_meta(garment, label, [(10 + i, 20), (40, 20)]))
            )


def test_evaluate_command_end_to_end(tmp_path, monkeypatch, capsys):
    from clothgrasp_ros.cli import main

    record = {}
    for name, module in _fake_modules(record).items():
        monkeypatch.setitem(sys.modules, name, module)
        if name == "clothgrasp_ros.perception.pipeline":  # protocol imported the real one
            monkeypatch.setattr(protocol, "GraspDetector", module.GraspDetector)
    data = tmp_path / "data"
    data.mkdir()
    _write_dataset(data)
    out_json, out_md, figs = tmp_path / "r.json", tmp_path / "r.md", tmp_path / "figs"
    rc = main(
        [
            "evaluate",
            "--dataset",
            str(data),
            "--seed",
            "1",
            "--json",
            str(out_json),
            "--markdown",
            str(out_md),
            "--figures",
            str(figs),
            "--quiet",
        ]
    )
    assert rc == 0
    res = json.loads(out_json.read_text())
    assert res["table1"]["NS"]["NS"] == 100.0 and res["table1"]["W"]["W"] == 100.0
    assert res["table2"]["pants"]["mean_best"] == 1.0 and res["table3"]["shirt"]["both"] == 100.0
    # 5 per class at 0.6 -> 3 train, 2 test per class
    assert res["protocol"]["train_samples"] == 9 and res["protocol"]["test_samples"] == 6
    assert record["train"] == res["protocol"]["train_names"] and record["train_cloud_ok"]
    assert record["detector"] == "net"  # the config's keypart_detector (the default) trains
    test_names = {r["name"] for r in res["records"]}
    assert test_names.isdisjoint(record["train"])
    assert os.path.basename(record["model"]) == "model" and not os.path.exists(
        record["model"]
    )  # temp model cleaned
    assert "| NS (neck shirt) | 100.0 / " in out_md.read_text()
    assert (figs / "confusion.png").read_bytes()[:8] == PNG_MAGIC
    assert (figs / "worst_failures.png").read_bytes()[:8] == PNG_MAGIC
    assert "Table 1." in capsys.readouterr().out


def test_evaluate_command_with_model_tests_everything(tmp_path, monkeypatch):
    from clothgrasp_ros.cli import main

    record = {}
    for name, module in _fake_modules(record).items():
        monkeypatch.setitem(sys.modules, name, module)
        if name == "clothgrasp_ros.perception.pipeline":  # protocol imported the real one
            monkeypatch.setattr(protocol, "GraspDetector", module.GraspDetector)
    data = tmp_path / "data"
    data.mkdir()
    _write_dataset(data, per_class=2)
    model = tmp_path / "m.npz"
    model.write_text("fake")
    out_json = tmp_path / "r.json"
    assert (
        main(
            [
                "evaluate",
                "--dataset",
                str(data),
                "--model",
                str(model),
                "--json",
                str(out_json),
                "--quiet",
            ]
        )
        == 0
    )
    res = json.loads(out_json.read_text())
    assert res["counts"]["samples"] == 6 and "train" not in record
    assert record["model"] == str(model)


def test_evaluate_command_bad_input_is_one_line(tmp_path, capsys):
    from clothgrasp_ros.cli import main

    assert main(["evaluate", "--dataset", str(tmp_path / "missing"), "--train-split", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--train-split" in err[0]
    assert (
        main(["evaluate", "--dataset", str(tmp_path), "--model", str(tmp_path / "nope.npz")]) == 2
    )
    assert "nope.npz" in capsys.readouterr().err


def test_evaluate_command_rejects_bad_meta(tmp_path, monkeypatch, capsys):
    from clothgrasp_ros.cli import main

    for name, module in _fake_modules({}).items():
        monkeypatch.setitem(sys.modules, name, module)
        if name == "clothgrasp_ros.perception.pipeline":  # protocol imported the real one
            monkeypatch.setattr(protocol, "GraspDetector", module.GraspDetector)
    (tmp_path / "a.pcd").write_bytes(b"")
    (tmp_path / "a.json").write_text(json.dumps({"class": "sock", "keypart": {"label": "waist"}}))
    assert main(["evaluate", "--dataset", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "a.json" in err and "class" in err
