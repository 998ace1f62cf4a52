"""Dataset folders: loading, schema validation, clear errors naming the file."""

import copy
import json
import os
import shutil

import numpy as np
import pytest

from clothgrasp_ros.io.dataset import (
    iter_dataset,
    list_samples,
    load_sample,
    save_labels,
    save_sample,
    validate_meta,
)
from clothgrasp_ros.types import OrganizedCloud

META = {
    "format": "clothgrasp-sample/1",
    "class": "tshirt",
    "keypart": {"label": "neck_tshirt", "polygon_uv": [[1, 1], [3, 1], [3, 3]], "visible": True},
    "grasp_points": [
        {"uv": [1.0, 2.0], "xyz": [0.0, 0.0, 1.0], "visible": True},
        {"uv": [2.0, 2.0], "xyz": [0.01, 0.0, 1.0], "visible": False},
    ],
    "camera": {"fx": 525.0, "fy": 525.0, "cx": 2.0, "cy": 1.5, "width": 5, "height": 4},
    "generator": {"seed": 1},
}


def _cloud():
    xyz = np.ones((4, 5, 3), np.float32)
    xyz[0, 0] = np.nan
    rgb = np.arange(60, dtype=np.uint8).reshape(4, 5, 3)
    return OrganizedCloud(xyz, rgb)


@pytest.fixture
def folder(tmp_path):
    mask = np.zeros((4, 5), bool)
    mask[1:3, 1:4] = True
    save_sample(tmp_path, "b", _cloud(), META, mask)
    save_sample(tmp_path, "a", _cloud(), META)
    return tmp_path


def test_round_trip(folder):
    assert list_samples(folder) == ["a", "b"]
    a, b = list(iter_dataset(folder))
    assert a.name == "a" and a.mask is None and a.paths["mask"] is None
    assert b.cloud == _cloud() and b.meta == META
    assert b.mask.dtype == bool and b.mask.sum() == 6 and b.mask[1, 1]
    assert b.camera.cx == 2.0
    assert load_sample(folder / "b.pcd").meta["class"] == "tshirt"


def test_missing_json_names_file(folder):
    (folder / "a.json").unlink()
    with pytest.raises(ValueError, match=r"a\.json: missing"):
        list(iter_dataset(folder))


def test_missing_pcd_names_file(folder):
    (folder / "b.pcd").unlink()
    with pytest.raises(ValueError, match=r"b\.pcd: missing"):
        load_sample(folder / "b.pcd")


def test_malformed_json_names_file(folder):
    (folder / "b.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"b\.json: malformed JSON"):
        load_sample(folder / "b.pcd")


def test_bad_mask_size(folder):
    shutil.copy(folder / "b_mask.png", folder / "keep.png")
    import cv2

    cv2.imwrite(str(folder / "b_mask.png"), np.zeros((3, 3), np.uint8))
    with pytest.raises(ValueError, match=r"b_mask\.png: mask is 3x3"):
        load_sample(folder / "b.pcd")


def test_cloud_camera_size_mismatch(folder):
    meta = copy.deepcopy(META)
    meta["camera"]["width"] = 6
    (folder / "a.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"a\.pcd: cloud is 5x4"):
        load_sample(folder / "a.pcd")


@pytest.mark.parametrize(
    "edit, word",
    [
        (lambda m: m.update({"format": "other/2"}), "format"),
        (lambda m: m.update({"class": "sock"}), "'class'"),
        (lambda m: m["keypart"].update({"label": "waist"}), "keypart.label"),
        (lambda m: m["keypart"].update({"polygon_uv": [[1, 2]]}), "polygon_uv"),
        (lambda m: m["keypart"].update({"visible": 1}), "keypart.visible"),
        (lambda m: m.update({"grasp_points": m["grasp_points"] * 2}), "at most two"),
        (lambda m: m.update({"grasp_points": {}}), "grasp_points"),
        (lambda m: m.update({"class": "none"}), "keypart.label must be 'none'"),
        (lambda m: m["keypart"].update({"polygon_uv": []}), "at least 3"),
        (lambda m: m["grasp_points"][1].update({"xyz": [0, 0]}), r"grasp_points\[1\]\.xyz"),
        (
            lambda m: m["grasp_points"][0].update({"uv": [0, float("nan")]}),
            r"grasp_points\[0\]\.uv",
        ),
        (lambda m: m["grasp_points"][0].pop("visible"), r"grasp_points\[0\]\.visible"),
        (lambda m: m["camera"].pop("fx"), "camera.fx"),
        (lambda m: m["camera"].update({"fy": -1}), "positive"),
        (lambda m: m.pop("keypart"), "keypart"),
    ],
)
def test_validate_meta_errors(edit, word):
    meta = copy.deepcopy(META)
    edit(meta)
    with pytest.raises(ValueError, match=f"^f.json: .*{word}"):
        validate_meta(meta, "f.json")


def test_validate_meta_accepts_missing_format_and_generator():
    meta = copy.deepcopy(META)
    del meta["format"], meta["generator"]
    assert validate_meta(meta, "x") is meta
    with pytest.raises(ValueError, match="JSON object"):
        validate_meta([], "x")


def test_save_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="name"):
        save_sample(tmp_path, "a/b", _cloud(), META)
    with pytest.raises(ValueError, match="mask"):
        save_sample(tmp_path, "a", _cloud(), META, np.zeros((2, 2), bool))
    bad = copy.deepcopy(META)
    bad["class"] = "sock"
    with pytest.raises(ValueError, match="class"):
        save_sample(tmp_path, "c", _cloud(), bad)
    assert not (tmp_path / "c.pcd").exists()


def test_list_samples_not_a_folder(tmp_path):
    with pytest.raises(ValueError, match="not a dataset folder"):
        list_samples(tmp_path / "nope")


def _none_meta():
    meta = copy.deepcopy(META)
    meta["class"] = "none"
    meta["keypart"] = {"label": "none", "polygon_uv": [], "visible": False}
    meta["grasp_points"] = []
    return meta


def test_validate_meta_none_class_and_hidden_keypart():
    meta = _none_meta()
    assert validate_meta(meta, "x") is meta
    del meta["keypart"], meta["grasp_points"]
    validate_meta(meta, "x")  # a textile: no key part, nothing to grasp
    with pytest.raises(ValueError, match="must be empty for class 'none'"):
        validate_meta(dict(_none_meta(), grasp_points=copy.deepcopy(META["grasp_points"])), "x")
    with pytest.raises(ValueError, match="visible must be false for class 'none'"):
        m = _none_meta()
        m["keypart"]["visible"] = True
        validate_meta(m, "x")
    hidden = copy.deepcopy(META)
    hidden["keypart"].update({"polygon_uv": [], "visible": False})
    hidden["grasp_points"] = hidden["grasp_points"][:1]
    hidden["grasp_points"][0]["xyz"] = None  # no depth under the point
    validate_meta(hidden, "x")


def test_labels_apart_from_frames(tmp_path):
    frames, labels = tmp_path / "frames", tmp_path / "labels"
    save_sample(frames, "a", _cloud(), META)
    save_sample(frames, "b", _cloud(), META)
    (frames / "a.json").unlink()
    (frames / "b.json").unlink()
    pcd_bytes = (frames / "a.pcd").read_bytes()
    mask = np.zeros((4, 5), bool)
    mask[1:3, 1:4] = True
    p = save_labels(labels, "a", _none_meta(), mask)
    assert p["pcd"] is None and sorted(os.listdir(labels)) == ["a.json", "a_mask.png"]
    assert (frames / "a.pcd").read_bytes() == pcd_bytes  # the frame is never written
    assert list_samples(frames, labels) == ["a"]
    (s,) = list(iter_dataset(frames, labels))
    assert s.meta["class"] == "none" and (s.mask == mask).all()
    assert s.paths["json"] == str(labels / "a.json")
    save_labels(labels, "a", _none_meta())  # no mask now: the old one goes
    assert sorted(os.listdir(labels)) == ["a.json"]
    with pytest.raises(ValueError, match="mask must have shape"):
        save_labels(labels, "a", _none_meta(), np.zeros((2, 2), bool))
    with pytest.raises(ValueError, match="name"):
        save_labels(labels, "../x", _none_meta())
    with pytest.raises(ValueError, match="not a labels folder"):
        list_samples(frames, tmp_path / "nowhere")
