"""The one usable-cloud rule, the empty results and the warm-up scene."""

import numpy as np
import pytest

from clothgrasp_ros.perception.results import empty_grasp, empty_keypart, empty_wrinkles
from clothgrasp_ros.perception.scene.cloud_check import MIN_SIDE, unusable_reason
from clothgrasp_ros.perception.warmup import warmup_cloud
from clothgrasp_ros.types import OrganizedCloud


def _cloud(h, w, z=1.0):
    xyz = np.zeros((h, w, 3), np.float32)
    xyz[..., 2] = z
    return OrganizedCloud(xyz=xyz)


def test_unusable_reasons():
    assert unusable_reason(_cloud(MIN_SIDE, MIN_SIDE)) is None
    assert unusable_reason(_cloud(1, 500)) == (
        "the cloud is not organized (HEIGHT 1, 500 points): the method needs an image"
    )
    assert (
        unusable_reason(_cloud(MIN_SIDE - 1, 100))
        == f"the cloud is too small (100 x {MIN_SIDE - 1})"
    )
    assert (
        unusable_reason(_cloud(100, MIN_SIDE - 1))
        == f"the cloud is too small ({MIN_SIDE - 1} x 100)"
    )
    assert unusable_reason(_cloud(40, 40, z=np.nan)) == "the cloud has no valid point"
    with pytest.raises(TypeError, match="cloud"):
        unusable_reason(np.zeros((40, 40, 3)))


def test_empty_results_have_the_frame_shape():
    k = empty_keypart((5, 7))
    assert (
        k.label is None and k.mask.shape == (5, 7) and not k.mask.any() and k.score == float("inf")
    )
    assert (
        k.contour_rc.shape == (0, 2)
        and k.candidates_rc.shape == (0, 2)
        and k.candidate_labels == []
    )
    assert k.label_mask.dtype == np.uint8 and not k.label_mask.any()
    w = empty_wrinkles((5, 7))
    assert (
        w.vesselness.shape == (5, 7)
        and w.vesselness.dtype == np.float32
        and not w.vesselness.any()
    )
    assert (
        w.rc.shape == (0, 2)
        and w.xyz.shape == (0, 3)
        and w.roughness == {"entropy": 0.0, "mean": 0.0}
    )
    g = empty_grasp()
    assert g.rc.shape == (0, 2) and g.xyz.dtype == np.float32 and g.indices == ()


def test_warmup_scene():
    cloud = warmup_cloud((48, 64))
    assert cloud.shape == (48, 64) and cloud.xyz.dtype == np.float32 and cloud.valid.all()
    z = cloud.xyz[..., 2]
    # the garment stands 3 cm (+- 4 mm ripples) above the table; the opening is 2 cm deeper
    assert 0.95 < z[24, 2] < 1.01 and z[24, 2] - z[24, 20] > 0.025
    assert z[24, 32] - z[24, 20] > 0.01
    with pytest.raises(ValueError, match="shape"):
        warmup_cloud((0, 10))
