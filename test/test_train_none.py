"""Training examples of frames with no key part to see: only ``none`` descriptors."""

import types

import numpy as np

from clothgrasp_ros.perception.keypart.paper.training import sample_examples
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.generator import make_sample, sample_seed


class _FakeScene:
    """The scene stages: the whole frame is garment."""

    config = None

    def prepare(self, cloud, mask=None):
        return types.SimpleNamespace(garment=np.ones(cloud.shape, bool))


class _FakePaper:
    """``n`` candidates; every candidate's region is the whole frame; descriptor i is [i, i]."""

    def __init__(self, n):
        self.n = n

    def needs_openings(self):
        return False

    def candidates(self, frame, openings=None):
        return types.SimpleNamespace(rc=np.array([[1, 1]] * self.n))

    def describe(self, frame, starts, openings=None):
        full = np.ones(frame.garment.shape, bool)
        return [(None, full, np.array([i, i], float)) for i in range(len(starts))]


def _examples(n, sample, **kw):
    return sample_examples(_FakeScene(), sample, paper=_FakePaper(n), **kw)


def _sample(meta):
    return types.SimpleNamespace(meta=meta, cloud=types.SimpleNamespace(shape=(4, 4)), mask=None)


def test_none_sample_gives_only_none_even_on_a_region_covering_everything():
    textile = {"class": "none", "keypart": {"label": "none", "polygon_uv": [], "visible": False}}
    descs, labels = _examples(3, _sample(textile), max_negatives=None)
    assert labels == ["none", "none", "none"]
    assert [d.tolist() for d in descs] == [[0, 0], [1, 1], [2, 2]]
    descs, labels = _examples(3, _sample(textile))
    assert labels == ["none"] and descs[0].tolist() == [0, 0]  # at most 1 negative by default
    # a garment whose key part is hidden: its polygon is not a positive
    hidden = {
        "class": "shirt",
        "keypart": {
            "label": "neck_shirt",
            "polygon_uv": [[0, 0], [3, 0], [3, 3]],
            "visible": False,
        },
    }
    _, labels = _examples(2, _sample(hidden), max_negatives=None)
    assert labels == ["none", "none"]


def test_synthetic_napkin_gives_only_none_descriptors():
    cloud, meta, mask = make_sample("napkin", sample_seed(5, 0))
    sample = types.SimpleNamespace(meta=meta, cloud=cloud, mask=mask)
    descs, labels = sample_examples(
        GraspDetector(GraspDetector().config.replace(keypart_detector="paper")),
        sample,
        max_negatives=None,
    )
    assert len(labels) >= 1 and set(labels) == {"none"}
    assert all(d.ndim == 1 and np.isfinite(d).all() for d in descs)
