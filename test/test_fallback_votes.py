"""``fallback_min_votes``: when every candidate's k-NN majority is ``none``, the candidate with the
most votes for one key part is taken if it has at least that many."""

import numpy as np
import pytest

from clothgrasp_ros.io.dataset import iter_dataset
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart.paper.classifier import KeypartClassifier
from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.generator import generate_dataset


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    out = tmp_path_factory.mktemp("fallback")
    generate_dataset(str(out), count=1, seed=3)
    sample = next(iter_dataset(str(out)))
    det = GraspDetector(parallel=False)
    prep = det.prepare(sample.cloud)
    paper = PaperDetector(det.config)
    described = paper.describe(prep, paper.candidates(prep).rc)
    descs = [d for _, _, d in described]
    assert sum(d is not None for d in descs) >= 2
    return sample.cloud, described


def _model(described, j, n_waist, n_tshirt=0):
    """10 training copies per candidate, all ``none`` except, for candidate ``j``, ``n_waist`` waist
    and ``n_tshirt`` neck t-shirt copies (each candidate's 10 nearest are its own copies)."""
    X, y = [], []
    for i, (_, _, d) in enumerate(described):
        if d is None:
            continue
        labels = ["waist"] * n_waist + ["neck_tshirt"] * n_tshirt if i == j else []
        labels += ["none"] * (10 - len(labels))
        X.extend([d] * 10)
        y.extend(labels)
    return KeypartClassifier(
        k=10, meta={"config": GraspDetectorConfig(keypart_detector="paper").to_dict()}
    ).fit(np.array(X), y)


def _detect(cloud, model, min_votes):
    # the region as the contour gave it (no waistband extension or neck ring)
    config = GraspDetectorConfig(
        keypart_detector="paper", fallback_min_votes=min_votes, waist_band_extend=False,
        neck_ring_px=0,
    )  # fmt: skip
    det = GraspDetector(config, model=model, parallel=False)
    return det.detect_keypart(det.prepare(cloud))


def test_fallback_takes_the_most_voted_key_part(frame):
    cloud, described = frame
    j = max(
        i for i, (_, _, d) in enumerate(described) if d is not None
    )  # the last examined candidate
    model = _model(described, j, n_waist=3)
    res = _detect(cloud, model, 3)
    assert all(
        lab == "none" for lab in res.candidate_labels
    )  # no candidate's majority is a key part
    assert res.label == "waist"
    region = described[j][1]
    assert np.array_equal(res.mask, region)  # its region
    assert res.score == pytest.approx(0.0)  # its waist neighbours are copies of it
    for min_votes in (4, 0):
        res = _detect(cloud, model, min_votes)
        assert res.label is None and not res.mask.any()


def test_fallback_prefers_more_votes(frame):
    cloud, described = frame
    j = max(i for i, (_, _, d) in enumerate(described) if d is not None)
    res = _detect(cloud, _model(described, j, n_waist=2, n_tshirt=3), 2)
    assert res.label == "neck_tshirt"  # 3 votes beat 2 (and 5 none)
    res = _detect(cloud, _model(described, j, n_waist=2, n_tshirt=3), 4)
    assert res.label is None


def test_a_recognised_candidate_is_not_overruled(frame):
    cloud, described = frame
    j = max(i for i, (_, _, d) in enumerate(described) if d is not None)
    res = _detect(cloud, _model(described, j, n_waist=6), 3)
    assert res.label == "waist" and res.candidate_labels[j] == "waist"
