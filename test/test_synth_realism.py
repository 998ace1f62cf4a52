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


def test_thin_runs_of_a_mask_are_removed_along_rows():
    from clothgrasp_ros.synth.sensor import thin_runs_removed

    m = np.zeros((3, 20), bool)
    m[0, 2:4] = True  # 2 px: removed at min_px 3
    m[0, 8:11] = True  # 3 px: kept
    m[1, 5:15] = True  # 10 px: kept
    m[2, :] = True  # a whole row: kept
    got = thin_runs_removed(m, 3)
    want = m.copy()
    want[0, 2:4] = False
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(thin_runs_removed(m, 0), m)
    np.testing.assert_array_equal(thin_runs_removed(m, 1), m)


def test_physics_sensor_fills_thin_shadows_and_keeps_fold_edges():
    # A step 2 cm high (a fold's edge) at 1 m: the projector 7.5 cm to the right
    # shadows fx b (1/z_near - 1/z_far) ~ 1 px behind it, which the physics sensor
    # fills; a 40 cm step shadows some 24 px, which stays lost. No edge dropout.
    from clothgrasp_ros.synth.physics.look import sensor_depth
    from clothgrasp_ros.synth.physics.scene import physics_sensor
    from clothgrasp_ros.synth.sensor import SensorModel

    depth = np.full((40, 200), 1.0, np.float32)
    depth[:, 100:] = 0.98  # the near side of a low fold, right of the jump
    lin = np.full((40, 200, 3), 0.5, np.float32)
    cloth = np.zeros((40, 200), bool)
    cloth[:, 100:] = True
    sensor = physics_sensor()
    out = sensor_depth(depth, lin, cloth, np.random.default_rng(0), sensor, 525.0)
    lost = ~np.isfinite(out)
    assert lost[:, sensor.nan_columns :].sum() == 0
    assert lost[:, : sensor.nan_columns].all()
    old = SensorModel()  # the procedural engine's: the shadow and the jump's pixels go
    out_old = sensor_depth(depth, lin, cloth, np.random.default_rng(0), old, 525.0)
    assert (~np.isfinite(out_old[:, old.nan_columns :])).sum() > 0
    depth[:, 100:] = 0.6  # a tall object: its shadow is wider than the window
    out = sensor_depth(depth, lin, cloth, np.random.default_rng(0), sensor, 525.0)
    lost = ~np.isfinite(out[:, sensor.nan_columns :])
    assert 15 <= lost.sum(axis=1).min() <= lost.sum(axis=1).max() <= 35
