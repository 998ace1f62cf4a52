"""Synthetic frames against the real ones: sensor statistics measured the same way on both."""

import numpy as np
import pytest

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.synth.garments import GARMENT_CLASSES
from clothgrasp_ros.synth.generator import SynthConfig, make_sample, sample_seed
from clothgrasp_ros.synth.sensor import frame_statistics

KEYS = ("inv_depth_step", "nan_fraction", "table_noise_1m")


@pytest.fixture(scope="module")
def synthetic_stats():
    # The real frames were taken about 1 m above the table, tilted by at most 7 degrees (README of
    # shared/realdata): compare under the same conditions.
    cfg = SynthConfig(height_range=(0.95, 1.05), max_tilt_deg=7.0)
    return [
        frame_statistics(make_sample(GARMENT_CLASSES[i % 3], sample_seed(2, i), cfg)[0])
        for i in range(6)
    ]


@pytest.mark.realdata
def test_sensor_statistics_within_30_percent_of_real(realdata, synthetic_stats):
    real = [frame_statistics(read_pcd(f)) for f in realdata]
    for key in KEYS:
        r = np.median([s[key] for s in real])
        s = np.median([s[key] for s in synthetic_stats])
        assert abs(s - r) <= 0.3 * r, (key, r, s)


def test_frame_statistics_on_a_known_plane():
    # A plane at 1 m quantised in steps of 0.004 m^-1, no noise: step 0.004, noise ~ 0.
    from clothgrasp_ros.synth.sensor import SensorModel, quantise_depth
    from clothgrasp_ros.types import KINECT_INTRINSICS as K

    u, v = np.meshgrid(np.arange(640), np.arange(480))
    z = 1.0 + 0.05 * (u / 640.0)  # a slanted plane
    zq = quantise_depth(z.astype(np.float32), SensorModel(inv_depth_step=0.004))
    zq[:, :10] = np.nan
    from clothgrasp_ros.types import OrganizedCloud

    st = frame_statistics(OrganizedCloud(K.backproject(u, v, zq)))
    assert st["nan_fraction"] == pytest.approx(10 / 640)
    assert st["inv_depth_step"] == pytest.approx(0.004, rel=0.1)
    assert st["table_noise_1m"] < 0.0025  # quantisation only: uniform over a 4 mm step
