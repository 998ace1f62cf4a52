"""Brute-force euclidean k-NN equal to scikit-learn's ``NearestNeighbors.kneighbors``, ties included.

Why not scikit-learn itself: in ``clothgrasp detect`` (bundled model, 742 x 329;
1-2 calls of 1-8 queries per frame, the wrinkle stages busy on the other core)
``NearestNeighbors(algorithm="brute").kneighbors`` took a median 2.5-26 ms per
frame (p90 15-180 ms, with the machine's load) against 0.7-1.0 ms here: its
OpenMP team waits for the busy core.  Limited to one thread it costs ~1 ms
more but breaks ties as a one-thread run, not as now.

This is scikit-learn 1.9's ``ArgKmin`` path redone: the same BLAS calls (one
``dgemm`` per chunk, ``ddot`` row norms, one BLAS thread), the same fixed-size
max-heaps per OpenMP thread's block of chunks, merged in thread order, and the
same introsort, so distances are bit for bit and indices element for element
scikit-learn's (``test/test_fast_paths.py``).
"""

from __future__ import annotations

import functools
import math
import os
import sys

import numpy as np
from numba import njit
from scipy.linalg import blas as _blas
from threadpoolctl import ThreadpoolController

__all__ = ["kneighbors_euclidean", "row_norms_sq", "sklearn_uses_brute_force", "sklearn_threads"]

_DBL_MAX = np.finfo(np.float64).max


def sklearn_uses_brute_force(n_samples: int, n_features: int, k: int) -> bool:
    """Whether scikit-learn's ``algorithm="auto"`` searches euclidean neighbours by brute force.

    Its rule: more than 15 features, or ``k >= n_samples // 2``; otherwise a
    KD-tree, which breaks ties its own way.
    """
    return n_features > 15 or min(k, n_samples) >= n_samples // 2


def row_norms_sq(X):
    """Squared L2 norm of each row of ``X`` (N, D) float64 with BLAS ``ddot``: (N,) float64."""
    ddot = _blas.ddot
    with _one_blas_thread():
        return np.array([ddot(row, row) for row in X], dtype=np.float64)


_CONTROLLER = None


def _one_blas_thread():
    """Context limiting BLAS to one thread, as ArgKmin does around its BLAS calls
    (a threaded ``dgemm`` rounds differently)."""
    global _CONTROLLER
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()  # finds the loaded BLAS libraries once
    return _CONTROLLER.limit(limits=1, user_api="blas")


def _physical_cores(cpus):
    """Distinct (package, core) among the CPU ids ``cpus`` (Linux sysfs), or None."""
    cores = set()
    try:
        for c in cpus:
            base = f"/sys/devices/system/cpu/cpu{c}/topology/"
            with open(base + "physical_package_id") as f:
                pkg = f.read().strip()
            with open(base + "core_id") as f:
                cores.add((pkg, f.read().strip()))
    except OSError:
        return None
    return len(cores) or None


def _cgroup_cpus():
    """CPU quota of the cgroup (v2 ``cpu.max`` or v1), rounded up, or None."""
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:
            quota, period = f.read().split()[:2]
        if quota != "max":
            return max(1, math.ceil(int(quota) / int(period)))
        return None
    except (OSError, ValueError):
        pass
    try:
        with open("/sys/fs/cgroup/cpu/cpu.cfs_quota_us") as f:
            quota = int(f.read())
        with open("/sys/fs/cgroup/cpu/cpu.cfs_period_us") as f:
            period = int(f.read())
        if quota > 0 and period > 0:
            return max(1, math.ceil(quota / period))
    except (OSError, ValueError):
        pass
    return None


@functools.lru_cache(maxsize=1)
def _usable_cpus():
    """The smallest of the usable CPUs, the physical cores among them and the cgroup quota
    (joblib's ``cpu_count(only_physical_cores=True)``, cached as scikit-learn caches it)."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cpus = list(range(os.cpu_count() or 1))
    n = len(cpus)
    for limit in (_physical_cores(cpus), _cgroup_cpus()):
        if limit is not None:
            n = min(n, limit)
    return max(1, n)


def sklearn_threads() -> int:
    """The OpenMP thread count of scikit-learn's ArgKmin, on which its tie handling depends.

    scikit-learn's rule (``_openmp_effective_n_threads``): ``OMP_NUM_THREADS``
    when set, else the usable CPUs capped by the physical cores and the cgroup
    quota.  An OpenMP limit set at run time (``threadpoolctl``) is not seen.
    """
    env = os.environ.get("OMP_NUM_THREADS", "")
    if env:
        try:
            return max(1, int(env.split(",")[0]))
        except ValueError:
            pass
    return _usable_cpus()


def _chunk_size():
    """scikit-learn's ``pairwise_dist_chunk_size`` (256 unless configured, which needs it imported)."""
    sklearn = sys.modules.get("sklearn")
    if sklearn is not None:
        return int(sklearn.get_config().get("pairwise_dist_chunk_size", 256))
    return 256


def kneighbors_euclidean(X, Y, k, Y_sq=None, n_threads=None, chunk_size=None):
    """The k nearest rows of ``Y`` for each row of ``X``, as scikit-learn computes them.

    Parameters
    ----------
    X : (Q, D) float64 C-contiguous
    Y : (N, D) float64 C-contiguous, N >= k
    k : int, 1 <= k <= N
    Y_sq : (N,) float64, optional
        :func:`row_norms_sq` of ``Y`` (computed when None).
    n_threads, chunk_size : int, optional
        scikit-learn's effective OpenMP thread count and
        ``pairwise_dist_chunk_size`` (default: what scikit-learn would use now).

    Returns
    -------
    distances : (Q, k) float64, ascending per row
    indices : (Q, k) intp
        Equal to ``NearestNeighbors(metric="euclidean").fit(Y).kneighbors(X, k)``
        (scikit-learn 1.9 ``ArgKmin`` path), ties included.
    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    Y = np.ascontiguousarray(Y, dtype=np.float64)
    Q, N = X.shape[0], Y.shape[0]
    k = int(k)
    if not 1 <= k <= N:
        raise ValueError(f"k must be in [1, {N}], got {k}")
    if Q == 0:
        return np.zeros((0, k)), np.zeros((0, k), np.intp)
    if Y_sq is None:
        Y_sq = row_norms_sq(Y)
    T = sklearn_threads() if n_threads is None else int(n_threads)
    cs = _chunk_size() if chunk_size is None else int(chunk_size)
    X_sq = row_norms_sq(X)
    xc = min(Q, cs)
    yc = min(N, cs)
    # Strategy of BaseDistancesReduction ("auto").
    on_y = not (N < Q or 4 * cs * T < Q)
    n_chunks = -(-N // yc) if on_y else -(-Q // xc)
    threads = min(n_chunks, T)
    # Squared distances max(0, (|x|^2 + (-2 x.y)) + |y|^2), the middle term by
    # one dgemm per (X chunk, Y chunk) with scikit-learn's operands and shapes.
    sq = np.empty((Q, N), np.float64)
    with _one_blas_thread():
        for x0 in range(0, Q, xc):
            x1 = min(x0 + xc, Q)
            for y0 in range(0, N, yc):
                y1 = min(y0 + yc, N)
                mid = _blas.dgemm(
                    -2.0, Y[y0:y1].T, X[x0:x1].T, trans_a=1
                )  # (n, m) Fortran = (m, n) C
                sq[x0:x1, y0:y1] = mid.T
    _finish_sq(sq, X_sq, Y_sq)
    dist, ind = _argkmin(sq, k, yc, threads, on_y)
    return dist, ind


@njit(cache=True, nogil=True)
def _finish_sq(sq, xx, yy):
    for i in range(sq.shape[0]):
        for j in range(sq.shape[1]):
            v = (xx[i] + sq[i, j]) + yy[j]
            sq[i, j] = v if v > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _heap_push(values, indices, size, val, val_idx):
    """``sklearn.utils._heap.heap_push``: fixed-size max-heap, a value >= the root is refused."""
    if val >= values[0]:
        return
    values[0] = val
    indices[0] = val_idx
    cur = 0
    while True:
        left = 2 * cur + 1
        right = left + 1
        if left >= size:
            break
        elif right >= size:
            if values[left] > val:
                swap = left
            else:
                break
        elif values[left] >= values[right]:
            if val < values[left]:
                swap = left
            else:
                break
        else:
            if val < values[right]:
                swap = right
            else:
                break
        values[cur] = values[swap]
        indices[cur] = indices[swap]
        cur = swap
    values[cur] = val
    indices[cur] = val_idx


@njit(cache=True, nogil=True)
def _swap(v, ix, i, j):
    t = v[i]
    v[i] = v[j]
    v[j] = t
    u = ix[i]
    ix[i] = ix[j]
    ix[j] = u


@njit(cache=True, nogil=True)
def _sift_down(v, ix, start, end):
    root = start
    while True:
        child = root * 2 + 1
        maxind = root
        if child < end and v[maxind] < v[child]:
            maxind = child
        if child + 1 < end and v[maxind] < v[child + 1]:
            maxind = child + 1
        if maxind == root:
            break
        _swap(v, ix, root, maxind)
        root = maxind


@njit(cache=True, nogil=True)
def _heapsort(v, ix):
    n = v.shape[0]
    start = (n - 2) // 2
    end = n
    while True:
        _sift_down(v, ix, start, end)
        if start == 0:
            break
        start -= 1
    end = n - 1
    while end > 0:
        _swap(v, ix, 0, end)
        _sift_down(v, ix, 0, end)
        end -= 1


@njit(cache=True, nogil=True)
def _insertion_sort(v, ix):
    for i in range(1, v.shape[0]):
        tv = v[i]
        ti = ix[i]
        j = i
        while j > 0 and v[j - 1] > tv:
            v[j] = v[j - 1]
            ix[j] = ix[j - 1]
            j -= 1
        v[j] = tv
        ix[j] = ti


@njit(cache=True, nogil=True)
def _introsort(v, ix, maxd):
    """``sklearn.utils._sorting.introsort_2way`` on ``v``, ``ix``.

    scikit-learn recurses on the left part and loops on the right one; the
    parts are disjoint, so a stack of pending (start, end, depth) segments
    gives the same result (no recursion: numba's cache of recursive functions
    is unreliable)."""
    stack = np.empty((2 * v.shape[0] + 2, 3), np.int64)
    top = 0
    stack[0, 0] = 0
    stack[0, 1] = v.shape[0]
    stack[0, 2] = maxd
    while top >= 0:
        s0 = stack[top, 0]
        s1 = stack[top, 1]
        d = stack[top, 2]
        top -= 1
        while s1 - s0 > 15:
            n = s1 - s0
            if d <= 0:
                _heapsort(v[s0:s1], ix[s0:s1])
                s0 = s1
                break
            d -= 1
            # inplace_median3
            p = s0 + n // 2
            last = s1 - 1
            if v[s0] > v[last]:
                _swap(v, ix, s0, last)
            if v[last] > v[p]:
                _swap(v, ix, last, p)
                if v[s0] > v[last]:
                    _swap(v, ix, s0, last)
            pivot = v[last]
            i = s0 + 1
            j = s1 - 2
            while True:
                while i <= j and v[i] < pivot:
                    i += 1
                while i <= j and v[j] > pivot:
                    j -= 1
                if i >= j:
                    break
                _swap(v, ix, i, j)
                i += 1
                j -= 1
            _swap(v, ix, i, last)
            top += 1
            stack[top, 0] = s0
            stack[top, 1] = i
            stack[top, 2] = d
            s0 = i + 1
        if s1 - s0 > 0:
            _insertion_sort(v[s0:s1], ix[s0:s1])


@njit(cache=True, nogil=True)
def _argkmin(sq, k, y_chunk, threads, on_y):
    """ArgKmin's heaps (parallel_on_X or parallel_on_Y with ``threads`` static
    chunks of Y, merged in thread order), its sort and its square root."""
    Q, N = sq.shape
    dist = np.full((Q, k), _DBL_MAX)
    ind = np.zeros((Q, k), np.intp)
    tv = np.empty(k)
    ti = np.empty(k, np.intp)
    n_chunks = (N + y_chunk - 1) // y_chunk
    q = n_chunks // threads
    r = n_chunks % threads
    for i in range(Q):
        if not on_y:
            for j in range(N):
                _heap_push(dist[i], ind[i], k, sq[i, j], j)
        else:
            for t in range(threads):
                # OpenMP schedule(static): thread t gets a contiguous block of chunks
                c0 = t * q + min(t, r)
                c1 = c0 + q + (1 if t < r else 0)
                tv[:] = _DBL_MAX
                ti[:] = -1
                for j in range(c0 * y_chunk, min(c1 * y_chunk, N)):
                    _heap_push(tv, ti, k, sq[i, j], j)
                for jj in range(k):
                    _heap_push(dist[i], ind[i], k, tv[jj], ti[jj])
        maxd = 2 * int(math.log2(k))
        _introsort(dist[i], ind[i], maxd)
        for jj in range(k):
            d = dist[i, jj]
            dist[i, jj] = math.sqrt(d if d > 0.0 else 0.0)
    return dist, ind
