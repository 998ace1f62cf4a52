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
