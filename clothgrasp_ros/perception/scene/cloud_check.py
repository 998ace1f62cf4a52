"""Whether the method can use a cloud, and corrupt readings made missing.

One rule for the offline detector and the nodes: a cloud is unusable when it
is not organized (the method works on an image), when a side is shorter than
:data:`MIN_SIDE` pixels, or when it has no valid point (:func:`unusable_reason`).
Points beyond :data:`MAX_RANGE_M` are treated as missing (:func:`sanitize_cloud`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ...types import OrganizedCloud

__all__ = [
    "MIN_SIDE",
    "MAX_RANGE_M",
    "unusable_reason",
    "sanitize_cloud",
    "check_garment_mask",
    "check_inputs",
]

#: Smallest image side the method works on (pixels).
MIN_SIDE = 32
#: Points with a coordinate beyond this (metres) are corrupt readings, treated as missing:
#: a Kinect-class camera measures up to ~10 m, and 1e20 m values would overflow float32
#: in the filters.
MAX_RANGE_M = 100.0


def unusable_reason(cloud: OrganizedCloud) -> Optional[str]:
    """Why the method cannot use ``cloud``, or None when it can.

    Parameters
    ----------
    cloud : OrganizedCloud

    Returns
    -------
    str or None
        ``"the cloud is not organized ..."`` (height 1), ``"the cloud is too
        small (W x H)"`` (a side < :data:`MIN_SIDE`), ``"the cloud has no
        valid point"``; None for a usable cloud.

    Raises
    ------
    TypeError
        ``cloud`` is not an OrganizedCloud.
    """
    if not isinstance(cloud, OrganizedCloud):
        raise TypeError(f"cloud must be an OrganizedCloud, got {type(cloud).__name__}")
    if not cloud.is_organized:
        return f"the cloud is not organized (HEIGHT 1, {cloud.width} points): the method needs an image"
    if min(cloud.shape) < MIN_SIDE:
        return f"the cloud is too small ({cloud.width} x {cloud.height})"
    if not cloud.valid.any():
        return "the cloud has no valid point"
    return None


def sanitize_cloud(cloud: OrganizedCloud) -> OrganizedCloud:
    """``cloud`` with points beyond :data:`MAX_RANGE_M` made NaN (the same object when there are none).

    Parameters
    ----------
    cloud : OrganizedCloud

    Returns
    -------
    OrganizedCloud
        Same shape, rgb and intrinsics; a point is NaN where any of its
        finite coordinates exceeds ``MAX_RANGE_M`` metres in magnitude.
    """
    xyz = cloud.xyz
    # One NaN-ignoring max first; the per-point mask only for a cloud that has such points.
    if not np.fmax.reduce(np.abs(xyz), axis=None, initial=0.0) > MAX_RANGE_M:
        return cloud
    with np.errstate(invalid="ignore"):
        far = (np.abs(xyz) > MAX_RANGE_M).any(
            axis=2
        )  # NaN compares False; +-inf is already invalid
    if not far.any():
        return cloud
    xyz = xyz.copy()
    xyz[far] = np.nan
    return OrganizedCloud(xyz=xyz, rgb=cloud.rgb, intrinsics=cloud.intrinsics)


def check_garment_mask(garment_mask, shape) -> np.ndarray:
    """``garment_mask`` as an (H, W) bool array of the cloud's ``shape``.

    Raises
    ------
    ValueError
        ``garment_mask`` does not have the shape ``(H, W)``.
    """
    m = np.asarray(garment_mask)
    if m.shape != tuple(shape):
        raise ValueError(f"garment_mask must have the cloud's shape {tuple(shape)}, got {m.shape}")
    return m.astype(bool)


def check_inputs(cloud, garment_mask=None) -> Optional[np.ndarray]:
    """Refuse what no stage can take; the mask checked (:func:`check_garment_mask`) or None.

    Raises
    ------
    TypeError
        ``cloud`` is not an OrganizedCloud.
    ValueError
        ``garment_mask`` does not have the cloud's (H, W) shape.
    """
    if not isinstance(cloud, OrganizedCloud):
        raise TypeError(f"cloud must be an OrganizedCloud, got {type(cloud).__name__}")
    return None if garment_mask is None else check_garment_mask(garment_mask, cloud.shape)
