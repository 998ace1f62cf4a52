"""Viewpoint Feature Histogram (VFH), bin for bin equal to PCL 1.13 ``pcl::VFHEstimation``.

The paper (Martinez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.1) describes each
key-part region by PCL's VFH descriptor (Rusu et al., IROS 2010) and classifies
it with k-NN.  This module recomputes that descriptor in vectorised numpy with
the *default* settings of ``pcl::VFHEstimation`` as the Debian tool
``pcl_vfh_estimation`` (PCL 1.13.0) uses them: the tool reads x y z + normals
from the PCD file (it never estimates normals itself), sets no option and
computes one 308-float signature.

Layout of the 308 bins (``VFHSignature308``)::

    [  0: 45)  f1  angle of n2 in the Darboux (u, w) plane, atan2, in [-pi, pi]
    [ 45: 90)  f2  v . n2, in [-1, 1]
    [ 90:135)  f3  u . d / |d|, in [-1, 1]
    [135:180)  f4  shape distribution (distance): all ZERO by default
    [180:308)  viewpoint component, 128 bins

PCL's defaults and quirks reproduced here (PCL 1.13.0 sources
``features/include/pcl/features/vfh.h`` constructor,
``features/include/pcl/features/impl/vfh.hpp`` ``computeFeature`` and
``computePointSPFHSignature``, ``features/src/pfh.cpp``
``computePairFeatures``, ``common/impl/centroid.hpp`` ``compute3DCentroid``):

1. ``nr_bins_f_ = {45, 45, 45, 45}``, ``nr_bins_vp_ = 128``,
   ``normalize_bins_ = true``, ``normalize_distances_ = false``,
   ``size_component_ = false`` (constructor in vfh.h).
2. One SPFH of the centroid: every point i is paired with the pair
   (centroid point, centroid normal) (``computeFeature`` ->
   ``computePointSPFHSignature``).  The centroid normal is the plain *mean* of
   the normals, NOT re-normalised (``normal_centroid /= cp``).
3. The f1..f3 increment is ``100 / (N - 1)`` (float) although N pairs are
   binned, so each of the f1, f2, f3 blocks sums to ``100 * n_valid / (N - 1)``
   (slightly above 100); pairs rejected by ``computePairFeatures`` (point on the
   centroid, or d x n1 == 0) are skipped but still counted in N.
4. Angular bins: ``floor(45 * ((f + pi) * d_pi_))`` with
   ``d_pi_ = 1.0f / (2.0f * float(M_PI))`` for all three f1, f2, f3, clipped to
   [0, 44].  f2 and f3 lie in [-1, 1], so they only reach bins 15..29 of their
   45 (the other 30 bins of each block are always zero): PCL wastes them.
   ``full_range=True`` bins f2 and f3 over [-1, 1] instead (not PCL).
5. f4 block is zero: ``hist_incr_size_component = 0`` unless
   ``size_component_`` (default false).
6. Viewpoint direction ``d_vp_p = viewpoint - centroid`` is normalised as a
   *4-vector*: the viewpoint has w = 0 while ``compute3DCentroid`` sets the
   centroid's w = 1, so w = -1 takes part in ``normalize()``.  The cosines are
   therefore scaled by |v - c| / sqrt(|v - c|^2 + 1) (about 0.7 for a camera
   1 m away): the viewpoint histogram never reaches its outer bins.
7. Viewpoint bin ``floor(128 * (n . d_vp_p + 1) / 2)`` stored in a
   ``std::size_t``: a negative value (possible only with normals longer than 1)
   wraps to a huge number and is clipped to the LAST bin 127, not bin 0.
   Increment ``100 / N`` (all N normals, also those skipped in 3.), so this
   block sums to exactly 100.
8. Normals are used as given: PCL does not normalise them (longer normals move
   f2, f3 and the viewpoint bins).  NaN normals (what ``pcl_normal_estimation``
   writes for a point with fewer than 3 neighbours) are accepted like PCL does:
   left out of the mean normal; their pair gives f1 = f2 = NaN, binned to bin
   0 (``static_cast<int>(NaN)`` = INT_MIN, clamped), f3 its normal bin, and
   their viewpoint value goes to bin 127 (NaN -> size_t, clamped).
9. Everything is float32 like PCL (points and normals are ``float`` in
   ``PointNormal``; the centroid is a sequential float sum); the bin index
   expression itself is evaluated in double as in C++ (``f + M_PI``).

Total mass of the default histogram: ``3 * 100 * n_valid / (N - 1) + 100``,
i.e. about 400.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compute_vfh", "VFH_SIZE", "NR_BINS_F", "NR_BINS_VP"]

NR_BINS_F = 45
NR_BINS_VP = 128
VFH_SIZE = 4 * NR_BINS_F + NR_BINS_VP  # 308

# d_pi_ = 1.0f / (2.0f * static_cast<float>(M_PI)) (vfh.h constructor): a float constant,
# promoted to double in the bin expression.
_D_PI = float(np.float32(1.0) / (np.float32(2.0) * np.float32(np.pi)))


def _as_cloud(arr, name: str, allow_nan: bool = False) -> np.ndarray:
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be a real numeric array, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {a.shape}")
    a = a.astype(np.float32, copy=False)
    bad = np.isinf(a) if allow_nan else ~np.isfinite(a)
    if np.any(bad):
        what = "infinite" if allow_nan else "NaN or infinite"
        raise ValueError(f"{name} contains {what} values; drop those points first")
    return a


def _seq_mean(a: np.ndarray) -> np.ndarray:
    """Mean of (N, 3) float32 rows as a sequential float32 sum / N (like compute3DCentroid)."""
    s = np.cumsum(a, axis=0, dtype=np.float32)[-1]
    return (s / np.float32(a.shape[0])).astype(np.float32)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Explicit component form: faster than np.cross for (N, 3) float32 and keeps float32.
    return np.stack(
        (
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ),
        axis=1,
    )


def compute_vfh(
    points, normals, viewpoint=(0.0, 0.0, 0.0), full_range: bool = False
) -> np.ndarray:
    """VFH descriptor of a point set, equal to PCL 1.13 ``pcl::VFHEstimation`` defaults.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Point coordinates in metres (camera frame).  Cast to float32 like PCL's
        ``PointNormal``.  N >= 2, all finite.
    normals : (N, 3) array_like of float
        Surface normals of ``points``, used as given (PCL does not normalise
        them; orient them towards the viewpoint beforehand).  NaN rows are
        accepted and binned as PCL bins them (see the module notes, 8.);
        infinite values are not.
    viewpoint : (3,) array_like of float, optional
        Viewpoint (``setViewPoint``); PCL's and ``pcl_vfh_estimation``'s default
        is the origin, i.e. the camera of an optical-frame cloud.
    full_range : bool, optional
        False (default): PCL's binning.  True: bin f2 and f3 over their true
        range [-1, 1] instead of [-pi, pi] (PCL wastes 30 of each block's 45
        bins); not comparable with PCL descriptors.

    Returns
    -------
    (308,) ndarray of float32
        f1 (45) | f2 (45) | f3 (45) | f4 (45, all zero) | viewpoint (128).
        f1..f3 blocks each sum to ``100 * n_valid / (N - 1)``, the viewpoint
        block to 100; about 400 in total.

    Raises
    ------
    ValueError
        Shapes not (N, 3) or different N, N < 2 (PCL: "Input dataset must
        have at least 2 points!"), non-finite values, bad viewpoint.
    TypeError
        Non-numeric input.
    """
    p = _as_cloud(points, "points")
    n = _as_cloud(normals, "normals", allow_nan=True)
    if p.shape[0] != n.shape[0]:
        raise ValueError(f"normals must have as many rows as points: {n.shape[0]} != {p.shape[0]}")
    npts = p.shape[0]
    if npts < 2:
        # VFHEstimation::initCompute refuses fewer than 2 points.
        raise ValueError(
            f"points must hold at least 2 points (PCL VFHEstimation requires it), got {npts}"
        )
    vp = np.asarray(viewpoint, dtype=np.float64)
    if vp.shape != (3,) or not np.all(np.isfinite(vp)):
        raise ValueError(f"viewpoint must be 3 finite numbers, got {viewpoint!r}")
    vp = vp.astype(np.float32)

    # Step 1a/1b (computeFeature): XYZ centroid (compute3DCentroid, w = 1) and the
    # mean normal (sum / cp, not re-normalised).
    c = _seq_mean(p)
    # NaN normals (pcl_normal_estimation writes NaN where a point has < 3 neighbours) make
    # the cloud non-dense: the mean skips them (the is_dense == false branch of computeFeature);
    # no finite normal at all gives 0 / 0 = NaN as in PCL.
    finite_n = ~np.any(np.isnan(n), axis=1)
    cn = _seq_mean(n[finite_n]) if finite_n.any() else np.full(3, np.nan, np.float32)

    # ---- computePointSPFHSignature: pair (centroid, centroid normal) with each point ----
    # computePairFeatures(p1 = centroid, n1 = cn, p2 = p_i, n2 = n_i)
    dp = p - c  # dp2p1 = p2 - p1, w zeroed
    f4 = np.sqrt(np.einsum("ij,ij->i", dp, dp))  # float32
    ok = f4 != 0  # "distance between points is 0" -> skip
    f4s = np.where(ok, f4, np.float32(1))
    angle1 = (dp @ cn) / f4s
    angle2 = np.einsum("ij,ij->i", n, dp) / f4s
    # "Make sure the same point is selected as 1 and 2 for each pair": swap when
    # acos(|angle1|) > acos(|angle2|) (compared as float acos, like std::acos on floats).
    # A NaN normal compares False: no swap, f3 = angle1 stays finite, f1 and f2 become NaN.
    with np.errstate(invalid="ignore"):
        swap = np.arccos(np.abs(angle1)) > np.arccos(np.abs(angle2))
    u = np.where(swap[:, None], n, cn[None, :])  # n1_copy
    n2 = np.where(swap[:, None], cn[None, :], n)  # n2_copy
    d = np.where(swap[:, None], -dp, dp)
    f3 = np.where(swap, -angle2, angle1)
    v = _cross(d, u)  # v = dp2p1 x n1
    vn = np.sqrt(np.einsum("ij,ij->i", v, v))
    ok &= vn != 0  # "Norm of Delta x U is 0" -> skip
    v = v / np.where(vn != 0, vn, np.float32(1))[:, None]
    w = _cross(u, v)  # not normalised in PCL either
    f2 = np.einsum("ij,ij->i", v, n2)
    f1 = np.arctan2(np.einsum("ij,ij->i", w, n2), np.einsum("ij,ij->i", u, n2))

    # normalize_bins_: hist_incr = 100.0f / float(indices.size() - 1)
    hist_incr = np.float32(100.0) / np.float32(npts - 1)
    # PCL adds the float increment once per pair (hist_f_[i](h_index) += hist_incr), so a bin
    # hit c times holds the sequential float32 sum of c increments, not c * incr: look it up
    # in a float32 cumulative sum (numpy's cumsum is sequential) to match PCL bit for bit.
    acc_f = np.concatenate(
        ([0], np.cumsum(np.full(npts, hist_incr, np.float32), dtype=np.float32))
    )
    hist = np.zeros(VFH_SIZE, dtype=np.float32)
    for k, f in enumerate((f1, f2, f3)):
        f = f[ok].astype(np.float64)
        if full_range and k > 0:
            idx = np.floor(NR_BINS_F * ((f + 1.0) * 0.5))
        else:
            # floor(nr_bins * ((f + M_PI) * d_pi_)), in double as the C++ promotes it.
            idx = np.floor(NR_BINS_F * ((f + np.pi) * _D_PI))
        # static_cast<int>(NaN) is INT_MIN on x86 (cvttsd2si), clamped to bin 0 by
        # std::max(std::min(raw, nr_bins - 1), 0): NaN features land in the FIRST bin.
        idx = np.where(np.isnan(idx), 0, np.clip(idx, 0, NR_BINS_F - 1)).astype(np.intp)
        hist[k * NR_BINS_F : (k + 1) * NR_BINS_F] = acc_f[np.bincount(idx, minlength=NR_BINS_F)]
    # f4 block [135:180) stays zero: size_component_ is false by default.

    # ---- Step 2: viewpoint component ----
    # d_vp_p = (vp, 0) - (c, 1), normalised as a 4-vector (quirk 6).
    dv = vp - c
    dvn = np.sqrt(np.float32(dv @ dv) + np.float32(1.0))
    dv = (dv / dvn).astype(np.float32)
    alpha = ((n @ dv).astype(np.float64) + 1.0) * 0.5
    fi = np.floor(alpha * NR_BINS_VP)
    # size_t cast: negative (or NaN, from a NaN normal) -> huge -> clipped to the last bin
    # 127 by std::min; std::max<size_t>(0, fi) is a no-op (quirk 7).
    fi = np.where(~(fi >= 0), NR_BINS_VP - 1, np.minimum(fi, NR_BINS_VP - 1)).astype(np.intp)
    vp_incr = np.float32(100.0 / npts)  # float hist_incr = 100.0 / double(N)
    acc_v = np.concatenate(([0], np.cumsum(np.full(npts, vp_incr, np.float32), dtype=np.float32)))
    hist[4 * NR_BINS_F :] = acc_v[np.bincount(fi, minlength=NR_BINS_VP)]
    return hist
