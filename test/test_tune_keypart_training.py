"""tools/tune_keypart_training.py: its replay of training and detection equals the pipeline's."""

import os

import numpy as np
from tool_loader import load_tool

from clothgrasp_ros.io.dataset import load_sample
from clothgrasp_ros.perception.keypart.paper.training import train_model
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.generator import generate_dataset


def _tool():
    return load_tool("tune_keypart_training")


def test_train_set_takes_seeds_positives_and_the_first_negatives():
    tool = _tool()
    d = [np.full(3, float(i)) for i in range(8)]
    s = {
        "label": "waist",
        "seeds": [d[0]],
        "cands": [d[1], None, d[2], d[3], d[4], d[5]],
        "rel": [tool.NEG, -1, tool.POS, tool.AMBIGUOUS, tool.NEG, tool.NEG],
        "iou": [0.0, 0.0, 0.5, 0.1, 0.0, 0.0],
        "n_open": 0,
    }
    X, y = tool.train_set([s], 2)
    assert [x[0] for x in X] == [0, 1, 2, 4] and y == ["waist", "none", "waist", "none"]
    X, y = tool.train_set([s], None, min_iou=0.05)
    assert [x[0] for x in X] == [0, 1, 2, 3, 4, 5]
    assert y == ["waist", "none", "waist", "waist", "none", "none"]
    X, y = tool.train_set([s], 0)
    assert [x[0] for x in X] == [0, 2]


def test_replay_equals_clothgrasp_train_and_detect(tmp_path):
    tool = _tool()
    data = tmp_path / "d"
    generate_dataset(str(data), count=6, seed=11, textiles=0.2)
    samples = tool.build_cache(str(data), None, str(tmp_path / "cache.json"))
    # the cache file gives the same samples back
    again = tool.build_cache(str(data), None, str(tmp_path / "cache.json"))
    assert [s["name"] for s in again] == [s["name"] for s in samples]
    assert all(
        np.array_equal(a, b)
        for s, t in zip(samples, again)
        for a, b in zip(
            s["seeds"] + [c for c in s["cands"] if c is not None],
            t["seeds"] + [c for c in t["cands"] if c is not None],
        )
    )
    names = sorted(n[:-4] for n in os.listdir(data) if n.endswith(".pcd"))
    paths = [str(data / f"{n}.pcd") for n in names]
    train, test = samples[:4], samples[4:]
    # training: the same regions, in the same order, as clothgrasp train (1 negative per sample)
    X, y = tool.train_set(train, 1)
    model, X_ref, y_ref = train_model(paths[:4], max_negatives=1, loader=load_sample)
    assert y == y_ref and np.array_equal(np.stack(X), X_ref)
    # detection: the same label as the pipeline, on every sample (the bundled model, which
    # recognises these scenes; a 4-sample model recognises none)
    det = GraspDetector(GraspDetector().config.replace(keypart_detector="paper"))
    model = det.model
    labels = []
    for s, path in zip(samples, paths):
        want = det.detect_keypart(det.prepare(load_sample(path).cloud)).label
        got, _ = tool.detect(model, s, 0)
        assert got == want, s["name"]
        labels.append(got)
    assert any(lab is not None for lab in labels)  # the replay recognises something
    assert set(tool.score(model, test, 0)) >= {"found", "visible", "rejected", "nothing"}
