"""PCD v0.7 files <-> :class:`~clothgrasp_ros.types.OrganizedCloud` (contract).

The header is parsed and validated (:mod:`.pcd_header`) before anything is allocated: every
size the file claims is checked against the file's actual size (and, for
``binary_compressed``, against the largest expansion LZF can produce), so a
corrupt or hostile header that claims billions of points fails fast with a
``ValueError`` naming the file and the reason.

Decoding is numpy (``np.frombuffer`` with a structured dtype) plus the ``lzf``
module that pypcd4 itself uses.  pypcd4's own reader is not used because it
fails these cases (the second is shown in ``test/test_pcd.py``):

* it reads at most 10 non-comment header lines and trusts every size in
  them: ``lzf.decompress`` is called with the header's uncompressed size
  (up to 4 GiB) before anything is compared with the file's size, and its
  errors are ``RuntimeError`` / pydantic errors that do not name the file;
* its ASCII reader (``np.loadtxt(delimiter=" ")``) rejects runs of spaces
  (``'1  2 3'``) and reads PCL's ASCII ``rgb`` (written by PCL as a uint32
  integer, e.g. ``4278190335``; checked with PCL 1.13's
  ``pcl_convert_pcd_ascii_binary``) as the float value 4.28e9 instead of the
  packed bits (``test_ascii_rgb_as_pcl_writes_it``);
* its ASCII writer (``%.10f``) is not exact for float32 (``1.2345678e-4``
  comes back as ``1.234568e-4``) and writes a packed rgb float (often a
  denormal such as 0x00102030) as ``0.0000000000``.

Conventions
-----------
* Fields ``x y z`` are required; colour comes from ``rgb`` (FLOAT32 holding
  the packed bits ``0x00RRGGBB``, PCL's convention, or U/I 4) or ``rgba``
  (uint32 ``0xAARRGGBB``).  Other fields, and fields with ``COUNT > 1``, are
  skipped.  ``_`` padding fields are allowed.
* ``HEIGHT 1`` is an unorganized cloud: ``xyz`` has shape (1, N, 3).
* Missing points are NaN in x, y and z (as PCL writes them).
"""

from __future__ import annotations

import os
import struct

import lzf
import numpy as np

from ..types import OrganizedCloud
from .pcd_header import (
    _LZF_MAX_RATIO,
    _NUMPY_KIND,
    ENCODINGS,
    MAX_POINTS,
    PcdHeader,
    _fail,
    read_pcd_header,
)

__all__ = ["read_pcd", "write_pcd", "read_pcd_header", "PcdHeader", "ENCODINGS", "MAX_POINTS"]


def _lzf_decompress(path, blob: bytes, size: int) -> bytes:
    try:
        out = lzf.decompress(blob, size)
    except ValueError as exc:  # python-lzf: "error in compressed data" (a bad back reference)
        raise _fail(path, f"corrupt binary_compressed data: {exc}") from None
    if out is None or len(out) != size:
        got = "more" if out is None else len(out)
        raise _fail(
            path,
            f"corrupt binary_compressed data: decompressed to {got} bytes, header says {size}",
        )
    return out


def _lzf_literal(data: bytes) -> bytes:
    """A valid LZF stream made only of literal runs (for incompressible data)."""
    out = bytearray()
    for start in range(0, len(data), 32):
        chunk = data[start : start + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def _decode_ascii(path, h: PcdHeader, text: bytes):
    """ASCII data -> list of per-field arrays (only COUNT 1 fields; others None)."""
    ncols = sum(h.counts)
    # Each value needs at least one character and one separator.
    if len(text) < h.points * ncols * 2 - 1:
        raise _fail(
            path,
            f"truncated ascii data: {len(text)} bytes cannot hold {h.points} points "
            f"x {ncols} values",
        )
    tokens = text.split()
    if len(tokens) != h.points * ncols:
        raise _fail(
            path,
            f"ascii data holds {len(tokens)} values, expected {h.points} points x {ncols} = "
            f"{h.points * ncols}",
        )
    table = np.array(tokens, dtype=object).reshape(h.points, ncols)
    columns = []
    col = 0
    for name, t, s, c in zip(h.fields, h.types, h.sizes, h.counts):
        if c != 1:
            columns.append(None)
            col += c
            continue
        values = table[:, col]
        col += 1
        try:
            if t == "F":
                if name == "rgb" and s == 4:
                    # PCL's writer puts the uint32 of the bits, others the float value: accept both
                    # (a packed 0x00RRGGBB float is never an integer except 0, whose bits are 0).
                    columns.append(_ascii_packed_rgb(values))
                else:
                    columns.append(values.astype(np.float64).astype(f"<f{s}"))
            else:
                ints = np.array([int(v) for v in values], dtype=object)
                lo, hi = (
                    (0, 2 ** (8 * s) - 1)
                    if t == "U"
                    else (-(2 ** (8 * s - 1)), 2 ** (8 * s - 1) - 1)
                )
                if len(ints) and (ints.min() < lo or ints.max() > hi):
                    raise ValueError("out of range")
                columns.append(ints.astype(f"<{_NUMPY_KIND[t]}{s}"))
        except (ValueError, TypeError, OverflowError):
            raise _fail(
                path, f"ascii data: field {name!r} holds a value that is not a valid {t}{s}"
            ) from None
    return columns


def _ascii_packed_rgb(values) -> np.ndarray:
    out = np.empty(len(values), dtype="<u4")
    for i, v in enumerate(values):
        if isinstance(v, bytes):
            v = v.decode("ascii")
        if v.isdigit():
            out[i] = int(v)
        else:
            out[i] = np.array(float(v), dtype=np.float32).view(np.uint32)
    return out.view("<f4")


def _unpack_rgb(column: np.ndarray) -> np.ndarray:
    """Packed colour (float32 bits or uint32 0x??RRGGBB) -> (N, 3) uint8."""
    packed = (
        np.ascontiguousarray(column).view(np.uint32)
        if column.dtype.itemsize == 4
        else column.astype(np.uint32)
    )
    out = np.empty(packed.shape + (3,), dtype=np.uint8)
    out[..., 0] = (packed >> 16) & 0xFF
    out[..., 1] = (packed >> 8) & 0xFF
    out[..., 2] = packed & 0xFF
    return out


def read_pcd(path) -> OrganizedCloud:
    """Read a PCD v0.7 file into an :class:`OrganizedCloud`.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    OrganizedCloud
        ``xyz`` (HEIGHT, WIDTH, 3) float32 metres (NaN where missing), ``rgb``
        (HEIGHT, WIDTH, 3) uint8 when the file has an ``rgb`` or ``rgba``
        field, else None.  ``intrinsics`` is None (see ``cloud.camera()``).

    Raises
    ------
    ValueError
        When the file is not a readable PCD v0.7 file; the message names the
        file and the reason.  Nothing of the claimed size is allocated before
        the claim has been checked against the file's size.
    OSError
        When the file cannot be opened.
    """
    path = os.fspath(path)
    with open(path, "rb") as fp:
        h = read_pcd_header(path, fp)
        file_size = os.fstat(fp.fileno()).st_size
        remaining = file_size - h.data_offset
        for name in ("x", "y", "z"):
            if name not in h.fields:
                raise _fail(path, f"missing field {name!r} (fields: {' '.join(h.fields)})")
        colour = "rgb" if "rgb" in h.fields else ("rgba" if "rgba" in h.fields else None)
        for name in ("x", "y", "z") + ((colour,) if colour else ()):
            i = h.index(name)
            if h.counts[i] != 1:
                raise _fail(path, f"field {name!r} has COUNT {h.counts[i]}, expected 1")
        if colour is not None and h.sizes[h.index(colour)] != 4:
            raise _fail(path, f"field {colour!r} has SIZE {h.sizes[h.index(colour)]}, expected 4")
        needed = h.points * h.point_size
        if h.data == "binary":
            if remaining < needed:
                raise _fail(
                    path,
                    f"truncated binary data: {h.points} points x {h.point_size} bytes = "
                    f"{needed} bytes claimed, the file holds {remaining}",
                )
            buf = fp.read(needed)
            records = np.frombuffer(buf, dtype=h.dtype(), count=h.points)
            columns = [records[f"f{i}"] if c == 1 else None for i, c in enumerate(h.counts)]
        elif h.data == "binary_compressed":
            if remaining < 8:
                raise _fail(path, "truncated binary_compressed data: no size words after DATA")
            csize, usize = struct.unpack("<II", fp.read(8))
            if usize != needed:
                raise _fail(
                    path,
                    f"binary_compressed data: uncompressed size {usize} != {h.points} points x "
                    f"{h.point_size} bytes = {needed}",
                )
            if csize > remaining - 8:
                raise _fail(
                    path,
                    f"truncated binary_compressed data: {csize} compressed bytes claimed, "
                    f"the file holds {remaining - 8}",
                )
            if usize > csize * _LZF_MAX_RATIO + 64:
                raise _fail(
                    path,
                    f"corrupt binary_compressed data: {csize} compressed bytes cannot expand "
                    f"to the {usize} bytes claimed",
                )
            buf = _lzf_decompress(path, fp.read(csize), usize)
            # Field-major layout: all points' values of field 0, then field 1, ...
            columns = []
            offset = 0
            for t, s, c in zip(h.types, h.sizes, h.counts):
                nbytes = h.points * s * c
                if c == 1:
                    columns.append(
                        np.frombuffer(
                            buf, dtype=f"<{_NUMPY_KIND[t]}{s}", count=h.points, offset=offset
                        )
                    )
                else:
                    columns.append(None)
                offset += nbytes
        else:
            # An ascii value takes >= 2 bytes, so this bounds the read.
            if remaining < h.points * sum(h.counts) * 2 - 1:
                raise _fail(
                    path,
                    f"truncated ascii data: {remaining} bytes cannot hold {h.points} points "
                    f"x {sum(h.counts)} values",
                )
            columns = _decode_ascii(path, h, fp.read())
    hgt, wid = h.height, h.width
    xyz = np.empty((hgt * wid, 3), dtype=np.float32)
    for k, name in enumerate("xyz"):
        xyz[:, k] = columns[h.index(name)]
    rgb = None
    if colour is not None:
        i = h.index(colour)
        rgb = _unpack_rgb(columns[i]).reshape(hgt, wid, 3)
    return OrganizedCloud(xyz=xyz.reshape(hgt, wid, 3), rgb=rgb)


def _pack_rgb(rgb: np.ndarray) -> np.ndarray:
    c = rgb.reshape(-1, 3).astype(np.uint32)
    return ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).astype("<u4")


def write_pcd(path, cloud: OrganizedCloud, encoding: str = "binary_compressed") -> None:
    """Write an :class:`OrganizedCloud` as PCD v0.7 with fields ``x y z [rgb]``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to (over)write.
    cloud : OrganizedCloud
        Written as WIDTH = W, HEIGHT = H; ``rgb`` is a FLOAT32 field holding
        the packed bits 0x00RRGGBB (PCL's convention); no rgb field when
        ``cloud.rgb`` is None.
    encoding : {'ascii', 'binary', 'binary_compressed'}
        ``ascii`` writes floats with 9 significant digits (exact for float32),
        rgb included (as the packed float's value, which PCL's reader needs).

    Notes
    -----
    ``read_pcd(path) == cloud`` afterwards for every encoding (NaN-aware).
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding must be one of {ENCODINGS}, got {encoding!r}")
    if not isinstance(cloud, OrganizedCloud):
        raise TypeError(f"cloud must be an OrganizedCloud, got {type(cloud).__name__}")
    h, w = cloud.shape
    n = h * w
    xyz = cloud.xyz.reshape(n, 3)
    has_rgb = cloud.rgb is not None
    fields = ["x", "y", "z"] + (["rgb"] if has_rgb else [])
    k = len(fields)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(fields)}\n"
        f"SIZE {' '.join(['4'] * k)}\n"
        f"TYPE {' '.join(['F'] * k)}\n"
        f"COUNT {' '.join(['1'] * k)}\n"
        f"WIDTH {w}\nHEIGHT {h}\n"
        "VIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\n"
        f"DATA {encoding}\n"
    ).encode("ascii")
    packed = _pack_rgb(cloud.rgb) if has_rgb else None
    with open(os.fspath(path), "wb") as fp:
        fp.write(header)
        if encoding == "binary":
            rec = np.empty(n, dtype=[(f, "<f4") for f in fields])
            for i, f in enumerate("xyz"):
                rec[f] = xyz[:, i]
            if has_rgb:
                rec["rgb"] = packed.view("<f4")
            fp.write(rec.tobytes())
        elif encoding == "binary_compressed":
            raw = b"".join(
                [np.ascontiguousarray(xyz[:, i], dtype="<f4").tobytes() for i in range(3)]
                + ([packed.tobytes()] if has_rgb else [])
            )
            comp = lzf.compress(raw)
            if comp is None:  # incompressible: a literal-only stream is still valid LZF
                comp = _lzf_literal(raw)
            fp.write(struct.pack("<II", len(comp), len(raw)))
            fp.write(comp)
        else:
            cols = [np.char.mod("%.9g", xyz[:, i].astype(np.float64)) for i in range(3)]
            if has_rgb:
                # The packed float's value with 9 digits (exact; alpha 0 keeps it finite).
                # PCL 1.13 writes this field as the uint32 of its bits but reads it
                # back as a float value, so only the float form survives both PCL and
                # pypcd4; read_pcd accepts either form.
                cols.append(np.char.mod("%.9g", packed.view("<f4").astype(np.float64)))
            lines = cols[0]
            for c in cols[1:]:
                lines = np.char.add(np.char.add(lines, " "), c)
            fp.write(("\n".join(lines.tolist()) + "\n").encode("ascii"))
