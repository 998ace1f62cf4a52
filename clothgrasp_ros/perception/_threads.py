"""Thread pools of the stages, BLAS set to one thread, and the per-stage timer.

One small thread pool per purpose, shared by the stages that split work over
rows, and the stage pool (:data:`STAGE_POOL`) on which :func:`submit` runs a
stage beside the calling thread.

numba (``nogil=True``) and OpenCV release the GIL, so two threads use the two
cores of the target machine.  A pool is made again in a forked child, whose
copy of the parent's pool has no threads and would hang on its first task.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Dict

import threadpoolctl

__all__ = ["thread_pool", "one_blas_thread", "StageTimer", "STAGE_POOL", "Done", "submit"]

_POOLS = {}


def thread_pool(name: str, workers: int = 2) -> ThreadPoolExecutor:
    """The pool called ``name`` of this process (``min(workers, cpu_count)`` threads)."""
    pid = os.getpid()
    entry = _POOLS.get(name)
    if entry is None or entry[1] != pid:
        pool = ThreadPoolExecutor(
            max_workers=max(1, min(int(workers), os.cpu_count() or 1)), thread_name_prefix=name
        )
        _POOLS[name] = entry = (pool, pid)
    return entry[0]


_BLAS_SET = []


def one_blas_thread(fn):
    """Decorator: before ``fn`` first runs, BLAS (OpenBLAS of numpy and of OpenCV) is set to one
    thread for the process.

    The stages' BLAS calls are small (3 x 3 and 6 x 6 fits, a 4800 x 6 least-squares); with two
    BLAS threads each call waits for a second thread that the pipeline's own threads keep busy:
    ``np.linalg.lstsq`` of the table colour took 2.1 ms per call in the pipeline, 0.3 ms with one
    BLAS thread (line profile, 29 real frames).  OpenBLAS's setting is process-wide, and a
    per-call limit restored afterwards is not safe with calls from several threads
    (threadpoolctl lets only the thread that set a limit restore it: overlapping calls could
    leave either value behind), so it is set once, on first use, and left so; threadpoolctl's
    ``threadpool_limits`` changes it again at any time.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if not _BLAS_SET:
            _limit_blas()
        return fn(*args, **kwargs)

    return wrapper


def _limit_blas():
    with _LOCK:
        if _BLAS_SET:
            return

        threadpoolctl.threadpool_limits(limits=1, user_api="blas")
        # threadpoolctl makes this thread the only one allowed to change OpenBLAS until it
        # restores the limit; it is never restored, so give the control back.
        clear = getattr(
            getattr(threadpoolctl, "OpenBLASController", None), "clear_controlling_thread", None
        )
        if clear is not None:
            clear()
        _BLAS_SET.append(True)


_LOCK = threading.Lock()


class StageTimer:
    """``with timer("stage"):`` adds the block's wall time (ms) to ``timings[stage]``."""

    def __init__(self, timings: Dict[str, float]):
        self.timings = timings

    @contextmanager
    def __call__(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = self.timings.get(name, 0.0) + (time.perf_counter() - t0) * 1e3


#: The thread pool of the stages that run beside the calling thread (two workers: the depth
#: fill, the normals and the outline in :meth:`GraspDetector.prepare`, then the garment's
#: openings in the paper's key-part detector and the wrinkle stages in
#: :meth:`GraspDetector.detect`).  A task never waits for another task of this pool, so two
#: workers cannot deadlock.
STAGE_POOL = "clothgrasp-stages"


class Done:
    """The already computed result of a stage run without a pool (a Future's ``result``)."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def submit(pool, timings, name, fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` on ``pool`` (now, in this thread, when None), its wall time added
    to ``timings[name]`` in ms (each name is written by one thread only)."""

    def job():
        with StageTimer(timings)(name):
            return fn(*args, **kwargs)

    return Done(job()) if pool is None else pool.submit(job)
