"""Core data types shared by every layer (contract, see ``docs/design.md``).

Conventions
-----------
* Organized arrays are always ``(H, W, ...)``: row index first.
* A pixel given as ``(row, col)`` is called *rc*; one given as ``(u, v)``
  (column, row, the ROS / OpenCV convention) is called *uv*.  Every function
  says which it takes.
* Points are metres in the camera optical frame: x right, y down, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

__all__ = ["CameraIntrinsics", "OrganizedCloud", "KINECT_INTRINSICS"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a depth camera, in pixels.

    ``u = fx * x / z + cx`` and ``v = fy * y / z + cy``.
    """

    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5
    width: int = 640
    height: int = 480

    def __post_init__(self):
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(
                    f"CameraIntrinsics.{name} must be a positive finite number, got {value!r}"
                )
        for name in ("cx", "cy"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(
                    f"CameraIntrinsics.{name} must be finite, got {getattr(self, name)!r}"
                )
        for name in ("width", "height"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(
                    f"CameraIntrinsics.{name} must be positive, got {getattr(self, name)!r}"
                )

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, xyz: np.ndarray) -> np.ndarray:
        """Project (..., 3) points in metres to (..., 2) pixel (u, v) float64."""
        xyz = np.asarray(xyz, dtype=np.float64)
        z = xyz[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * xyz[..., 0] / z + self.cx
            v = self.fy * xyz[..., 1] / z + self.cy
        return np.stack([u, v], axis=-1)

    def backproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Pixel (u, v) and depth z (metres) to (..., 3) float32 points."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        z = np.asarray(z, dtype=np.float64)
        x = (u - self.cx) * z / self.fx
        y = (v - self.cy) * z / self.fy
        return np.stack([x, y, z], axis=-1).astype(np.float32)


KINECT_INTRINSICS = CameraIntrinsics()


@dataclass(frozen=True, eq=False)
class OrganizedCloud:
    """An organized (or unorganized) RGB-D point cloud.

    Parameters
    ----------
    xyz : (H, W, 3) float32 ndarray
        Points in metres, camera optical frame; NaN where there is no depth.
        An unorganized cloud of N points has ``H == 1`` and ``W == N``.
    rgb : (H, W, 3) uint8 ndarray or None
        Colour per point.
    intrinsics : CameraIntrinsics or None
        The camera that made the cloud, when known.

    Notes
    -----
    Arrays are stored as given when they already have the right dtype and are
    C-contiguous (no copy); otherwise they are converted.  Treat them as
    read-only: functions that change a cloud return a new one.
    """

    xyz: np.ndarray
    rgb: Optional[np.ndarray] = None
    intrinsics: Optional[CameraIntrinsics] = None
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        xyz = np.asarray(self.xyz)
        if xyz.ndim != 3 or xyz.shape[2] != 3:
            raise ValueError(f"OrganizedCloud.xyz must have shape (H, W, 3), got {xyz.shape}")
        if xyz.shape[0] == 0 or xyz.shape[1] == 0:
            raise ValueError(f"OrganizedCloud.xyz must not be empty, got shape {xyz.shape}")
        if not np.issubdtype(xyz.dtype, np.floating):
            raise TypeError(f"OrganizedCloud.xyz must be floating point, got {xyz.dtype}")
        object.__setattr__(self, "xyz", np.ascontiguousarray(xyz, dtype=np.float32))
        if self.rgb is not None:
            rgb = np.asarray(self.rgb)
            if rgb.shape != xyz.shape:
                raise ValueError(
                    f"OrganizedCloud.rgb must have shape {xyz.shape} like xyz, got {rgb.shape}"
                )
            if rgb.dtype != np.uint8:
                raise TypeError(f"OrganizedCloud.rgb must be uint8, got {rgb.dtype}")
            object.__setattr__(self, "rgb", np.ascontiguousarray(rgb))
        if self.intrinsics is not None and not isinstance(self.intrinsics, CameraIntrinsics):
            raise TypeError("OrganizedCloud.intrinsics must be a CameraIntrinsics or None")

    @property
    def height(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def width(self) -> int:
        return int(self.xyz.shape[1])

    @property
    def shape(self) -> tuple:
        """(H, W)."""
        return (self.height, self.width)

    @property
    def is_organized(self) -> bool:
        """True unless the cloud is a single row (PCL's ``HEIGHT 1``)."""
        return self.height > 1

    @property
    def valid(self) -> np.ndarray:
        """(H, W) bool: the point has finite x, y and z."""
        if "valid" not in self._cache:
            # The three components and-ed explicitly: ``np.isfinite(xyz).all(axis=2)`` reduces
            # over a 3-long strided axis and took 5.1 ms on a 640x480 cloud, this 0.8 ms.
            f = np.isfinite(self.xyz)
            self._cache["valid"] = f[:, :, 0] & f[:, :, 1] & f[:, :, 2]
        return self._cache["valid"]

    @property
    def depth(self) -> np.ndarray:
        """(H, W) float32 z in metres, NaN where the point is not valid."""
        if "depth" not in self._cache:
            d = self.xyz[:, :, 2].copy()
            d[~self.valid] = np.nan
            self._cache["depth"] = d
        return self._cache["depth"]

    def camera(self) -> CameraIntrinsics:
        """The intrinsics when known, else those estimated from the points.

        For an organized cloud the intrinsics are fitted by least squares to
        ``u = fx x / z + cx`` over the valid points; when fewer than 10 valid
        points exist or the fit is not plausible, the Kinect defaults
        (fx = fy = 525, cx = 319.5, cy = 239.5) sized to the cloud are used.
        """
        if self.intrinsics is not None:
            return self.intrinsics
        if "camera" not in self._cache:
            self._cache["camera"] = estimate_intrinsics(self)
        return self._cache["camera"]

    def __eq__(self, other):  # NaN-aware equality, used by tests
        if not isinstance(other, OrganizedCloud):
            return NotImplemented
        if self.xyz.shape != other.xyz.shape:
            return False
        if not np.array_equal(self.xyz, other.xyz, equal_nan=True):
            return False
        if (self.rgb is None) != (other.rgb is None):
            return False
        return self.rgb is None or np.array_equal(self.rgb, other.rgb)

    __hash__ = None


def estimate_intrinsics(cloud: OrganizedCloud) -> CameraIntrinsics:
    """Fit pinhole intrinsics to an organized cloud (see ``OrganizedCloud.camera``)."""
    h, w = cloud.shape
    default = CameraIntrinsics(
        fx=525.0 * w / 640.0,
        fy=525.0 * h / 480.0 if h > 1 else 525.0,
        cx=(w - 1) / 2.0,
        cy=(h - 1) / 2.0,
        width=w,
        height=max(h, 1),
    )
    if not cloud.is_organized:
        return default
    valid = cloud.valid & (cloud.xyz[:, :, 2] > 0)
    # Flat indices (row-major, the order of np.nonzero) and one 1-D gather: the same points as
    # np.nonzero + a 2-D gather, 1.2 ms instead of 2.5 ms on a 640x480 frame.
    flat = np.flatnonzero(valid)
    if flat.size < 10:
        return default
    if flat.size > 20000:  # a regular subsample is plenty for 4 unknowns
        step = flat.size // 20000 + 1
        flat = flat[::step]
    rows, cols = np.divmod(flat, w)
    p = cloud.xyz.reshape(-1, 3)[flat].astype(np.float64)
    a = p[:, 0] / p[:, 2]
    b = p[:, 1] / p[:, 2]
    try:
        (fx, cx), *_ = np.linalg.lstsq(
            np.stack([a, np.ones_like(a)], 1), cols.astype(np.float64), rcond=None
        )
        (fy, cy), *_ = np.linalg.lstsq(
            np.stack([b, np.ones_like(b)], 1), rows.astype(np.float64), rcond=None
        )
    except np.linalg.LinAlgError:
        return default
    if not (np.isfinite([fx, fy, cx, cy]).all() and fx > 1 and fy > 1):
        return default
    residual = np.abs(fx * a + cx - cols).max()
    if residual > 2.0:  # not a pinhole projection (e.g. a registered, resampled cloud)
        return default
    return CameraIntrinsics(
        fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy), width=w, height=h
    )
