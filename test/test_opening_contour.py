"""``opening_contour_scale``: a candidate on a large garment-mask opening gets a contour large
enough to reach the band around it (a t-shirt's neck seen close up is wider than the default
45-px contour)."""

import numpy as np

from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.types import OrganizedCloud


def _scene(hole_r=50):
    """A 240 x 320 table 1 m away, a 2 cm high garment with a round hole of radius ``hole_r``
    px (the table shows through it) and a 5 mm band around the hole."""
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    f = np.float32(525.0 * w / 640.0)
    d = np.hypot(v - 120, u - 160)
    garment = (np.abs(v - 120) < 110) & (np.abs(u - 160) < 150) & (d > hole_r)
    z = np.full((h, w), 1.0, np.float32)
    z[garment] -= 0.02
    z[garment & (d < hole_r + 15)] -= 0.005
    xyz = np.stack([(u - w / 2) * z / f, (v - h / 2) * z / f, z], axis=-1).astype(np.float32)
    return OrganizedCloud(xyz=xyz)


def _describe(scale):
    det = GraspDetector(GraspDetectorConfig(opening_contour_scale=scale), parallel=False)
    paper = PaperDetector(det.config)
    prep = det.prepare(_scene())
    lab, areas, _ = paper.opening_map(prep)
    assert lab[120, 160] > 0  # the hole is an opening of the garment mask
    r_eq = np.sqrt(areas[lab[120, 160] - 1] / np.pi)
    assert 48 < r_eq < 52
    ((contour, region, _),) = paper.describe(prep, np.array([[120, 160]]))
    far = np.hypot(*(contour - [120, 160]).T).max()
    rr, cc = np.nonzero(region)
    return far, np.hypot(rr - 120, cc - 160)


def test_default_contour_stays_in_its_crop():
    far, dist = _describe(0.0)
    assert far <= 45 * np.sqrt(2) + 1  # inside the 45-px crop
    assert dist.size == 0 or dist.max() <= 45 * np.sqrt(2) + 1


def test_large_opening_gets_a_larger_contour():
    far, dist = _describe(1.5)  # radius ceil(1.5 r_eq) ~ 75 px
    assert far > 50  # the contour reaches past the opening's edge, onto the band
    assert dist.size > 0 and dist.max() > 55  # the region holds garment pixels around the opening
    assert far <= np.ceil(1.5 * 52) * np.sqrt(2) + 1


def test_entropy_candidates_keep_the_default_radius():
    det = GraspDetector(GraspDetectorConfig(opening_contour_scale=1.5), parallel=False)
    prep = det.prepare(_scene())
    ((contour, _, _),) = PaperDetector(det.config).describe(
        prep, np.array([[200, 60]])
    )  # on the garment, no opening
    assert np.hypot(*(contour - [200, 60]).T).max() <= 45 * np.sqrt(2) + 1
