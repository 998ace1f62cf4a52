"""One small thread pool per purpose, shared by the stages that split work over rows.

numba (``nogil=True``) and OpenCV release the GIL, so two threads use the two
cores of the target machine.  A pool is made again in a forked child, whose
copy of the parent's pool has no threads and would hang on its first task.
"""

from __future__ import annotations

import functools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["thread_pool", "one_blas_thread"]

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
        import threadpoolctl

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
