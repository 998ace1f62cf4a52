"""GraspDetector's parallel wrinkle stage and warm-up keep the serial answers."""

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


def test_blas_is_set_to_one_thread_once_and_can_be_changed_back():
    """The first decorated call sets BLAS to one thread for the process; afterwards any thread
    can set it again (threadpoolctl's control is given back)."""
    import threading

    from threadpoolctl import threadpool_info, threadpool_limits

    from clothgrasp_ros.perception import _threads
    from clothgrasp_ros.perception._threads import one_blas_thread

    def blas_threads():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    _threads._BLAS_SET.clear()  # as in a fresh process

    @one_blas_thread
    def call():
        return blas_threads()

    done, first = threading.Event(), threading.Event()

    def first_use():  # on another thread, which stays alive (an executor's thread)
        call()
        first.set()
        done.wait(timeout=10)

    worker = threading.Thread(target=first_use)
    worker.start()
    try:
        assert first.wait(timeout=10)
        assert call() == {1} and blas_threads() == {1}
        with threadpool_limits(limits=2, user_api="blas"):
            assert blas_threads() == {2}  # the user's setting wins while it holds
        assert blas_threads() == {1}
    finally:
        done.set()
        worker.join(timeout=10)
