"""GraspDetector's parallel wrinkle stage and warm-up (issue 7) keep the serial answers."""

import numpy as np


def test_parallel_stages_give_the_serial_answers(tmp_path):
    import glob

    from clothgrasp_ros.io.pcd import read_pcd
    from clothgrasp_ros.perception.pipeline import GraspDetector
    from clothgrasp_ros.synth import generate_dataset

    generate_dataset(tmp_path, count=3, seed=7)
    serial = GraspDetector(parallel=False)
    par = GraspDetector(parallel=True)
    assert par.warmup() > 0
    for path in sorted(glob.glob(str(tmp_path / "*.pcd"))):
        cloud = read_pcd(path)
        a, b = serial.detect(cloud), par.detect(cloud)
        assert a.label == b.label
        np.testing.assert_array_equal(a.grasp.rc, b.grasp.rc)
        np.testing.assert_array_equal(a.keypart.candidates_rc, b.keypart.candidates_rc)
        assert a.keypart.candidate_labels == b.keypart.candidate_labels
        np.testing.assert_array_equal(a.keypart.mask, b.keypart.mask)
        np.testing.assert_array_equal(a.wrinkles.rc, b.wrinkles.rc)
        np.testing.assert_array_equal(a.wrinkles.vesselness, b.wrinkles.vesselness)
        assert a.roughness == b.roughness
        assert set(a.timings_ms) == set(b.timings_ms)
