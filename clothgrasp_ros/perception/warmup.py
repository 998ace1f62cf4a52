"""A small synthetic scene for :meth:`GraspDetector.warmup`: a tilted table and a rippled garment.

Running the detector on it once loads numba's cached kernels, the model and
the thread pools before the first real frame.
"""

from __future__ import annotations

import numpy as np

from ..types import OrganizedCloud

__all__ = ["warmup_cloud"]


def warmup_cloud(shape=(240, 320)) -> OrganizedCloud:
    """The warm-up scene as an organized cloud.

    Parameters
    ----------
    shape : (int, int)
        (H, W) in pixels; the focal length is 525 px scaled to a width of 640.

    Returns
    -------
    OrganizedCloud
        ``xyz`` (H, W, 3) float32 metres: a table 1 m away tilted 0.0003 m per
        row, an elliptic garment 3 cm above it with ripples of 4 mm and an
        opening 2 cm deep at its centre, like a neck.

    Raises
    ------
    ValueError
        A side of ``shape`` is smaller than 1.
    """
    h, w = int(shape[0]), int(shape[1])
    if h < 1 or w < 1:
        raise ValueError(f"shape must be (H, W) with both >= 1, got {tuple(shape)!r}")
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    f = np.float32(525.0 * w / 640.0)
    z = 1.0 + 0.0003 * (v - h / 2)
    ell = ((u - w / 2) / (0.3 * w)) ** 2 + ((v - h / 2) / (0.3 * h)) ** 2
    cloth = ell < 1.0
    z = z - np.where(cloth, 0.03 + 0.004 * np.sin(u / 5.0) * np.cos(v / 7.0), 0.0)
    z = z - np.where(ell < 0.15, -0.02, 0.0) * cloth  # an opening, like a neck
    z = z.astype(np.float32)
    xyz = np.stack([(u - w / 2) * z / f, (v - h / 2) * z / f, z], axis=-1).astype(np.float32)
    return OrganizedCloud(xyz=xyz)
