"""One small thread pool per purpose, shared by the stages that split work over rows.

numba (``nogil=True``) and OpenCV release the GIL, so two threads use the two
cores of the target machine.  A pool is made again in a forked child, whose
copy of the parent's pool has no threads and would hang on its first task.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

__all__ = ["thread_pool"]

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


_BLAS = []


def one_blas_thread(fn):
    """Decorator: ``fn`` runs with BLAS (OpenBLAS of numpy and of OpenCV) limited to one thread.

    The stages' BLAS calls are small (3 x 3 and 6 x 6 fits, a 4800 x 6 least-squares); with two
    BLAS threads each call waits for a second thread that the pipeline's own threads keep busy:
    ``np.linalg.lstsq`` of the table colour took 2.1 ms per call in the pipeline, 0.3 ms with one
    BLAS thread (line profile, 29 real frames).  The limit is process-wide while ``fn`` runs
    (OpenBLAS has no per-thread setting) and is restored after it.
    """
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if not _BLAS:
            from threadpoolctl import ThreadpoolController

            _BLAS.append(ThreadpoolController())
        with _BLAS[0].limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
