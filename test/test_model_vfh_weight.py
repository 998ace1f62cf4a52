"""A vfh+shape(+context) model trained with another descriptor_vfh_weight is refused by the detector."""

import numpy as np
import pytest

from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart.paper.classifier import KeypartClassifier
from clothgrasp_ros.perception.pipeline import GraspDetector

N_DEFAULT = 329  # vfh (308) + 5 shape + 16 context features, the default descriptor


def _model(meta_config, n=N_DEFAULT):
    rng = np.random.default_rng(0)
    m = KeypartClassifier(k=3, meta={"config": meta_config} if meta_config is not None else None)
    return m.fit(rng.random((6, n)), ["neck_shirt", "waist", "none"] * 2)


def test_matching_weight_accepted():
    cfg = GraspDetectorConfig(keypart_detector="paper", descriptor_vfh_weight=1.0)
    det = GraspDetector(cfg, model=_model(cfg.to_dict()))
    assert det.model.n_features == N_DEFAULT


def test_other_weight_refused_with_reason():
    made = GraspDetectorConfig(keypart_detector="paper", descriptor_vfh_weight=0.5).to_dict()
    with pytest.raises(ValueError, match=r"descriptor_vfh_weight 0\.5 but the config has 1\.0"):
        GraspDetector(
            GraspDetectorConfig(keypart_detector="paper", descriptor_vfh_weight=1.0),
            model=_model(made),
        )


def test_model_without_record_accepted():
    det = GraspDetector(
        GraspDetectorConfig(keypart_detector="paper", descriptor_vfh_weight=2.0),
        model=_model(None),
    )
    assert det.model.n_features == N_DEFAULT


def test_bundled_model_matches_default_config():
    assert (
        GraspDetector(GraspDetectorConfig(keypart_detector="paper")).model.meta["config"][
            "descriptor_vfh_weight"
        ]
        == GraspDetectorConfig(keypart_detector="paper").descriptor_vfh_weight
    )


def test_vfh_shape_model_weight_checked_too():
    cfg = GraspDetectorConfig(
        keypart_detector="paper", descriptor="vfh+shape", descriptor_vfh_weight=1.0
    )
    assert GraspDetector(cfg, model=_model(cfg.to_dict(), n=313)).model.n_features == 313
    made = GraspDetectorConfig(
        keypart_detector="paper", descriptor="vfh+shape", descriptor_vfh_weight=0.5
    ).to_dict()
    with pytest.raises(ValueError, match=r"descriptor_vfh_weight 0\.5 but the config has 1\.0"):
        GraspDetector(cfg, model=_model(made, n=313))


def test_model_of_another_descriptor_refused():
    made = GraspDetectorConfig(keypart_detector="paper", descriptor="vfh+shape").to_dict()
    with pytest.raises(
        ValueError, match=r"313-value descriptors \(descriptor 'vfh\+shape'\).*makes 329"
    ):
        GraspDetector(GraspDetectorConfig(keypart_detector="paper"), model=_model(made, n=313))
