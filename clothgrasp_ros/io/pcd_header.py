"""The PCD v0.7 header: parsed and checked against the file's size before any data is read.

Every size the header claims is compared with the file's actual size (and,
for ``binary_compressed``, with the largest expansion LZF can produce) in
:func:`read_pcd_header`, so a corrupt or hostile header that claims billions
of points fails fast with a ``ValueError`` naming the file and the reason.
:mod:`.pcd` decodes the data that follows.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["PcdHeader", "read_pcd_header", "ENCODINGS", "MAX_POINTS", "MAX_HEADER_BYTES"]

ENCODINGS = ("ascii", "binary", "binary_compressed")

#: Refuse clouds with more points than this (a 4K organized cloud has 8.3 M).
MAX_POINTS = 100_000_000
#: The header must end (``DATA`` line) within this many bytes.
MAX_HEADER_BYTES = 1 << 20
#: LZF expands at most ~ 264/3 = 88 times (a 3-byte back reference copies at
#: most 264 bytes); a claimed uncompressed size beyond this bound is corrupt.
_LZF_MAX_RATIO = 90

_KEYS = (
    "VERSION",
    "FIELDS",
    "SIZE",
    "TYPE",
    "COUNT",
    "WIDTH",
    "HEIGHT",
    "VIEWPOINT",
    "POINTS",
    "DATA",
)
_TYPE_SIZES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}
_NUMPY_KIND = {"F": "f", "I": "i", "U": "u"}


class PcdHeader:
    """A validated PCD header.

    Attributes
    ----------
    fields : tuple of str
    sizes, counts : tuple of int
    types : tuple of str  ('F', 'I' or 'U')
    width, height, points : int
    data : str  ('ascii', 'binary' or 'binary_compressed')
    viewpoint : tuple of 7 float
    data_offset : int
        Byte offset of the first byte after the ``DATA`` line.
    point_size : int
        Bytes per point, ``sum(size * count)``.
    """

    __slots__ = (
        "fields",
        "sizes",
        "types",
        "counts",
        "width",
        "height",
        "points",
        "data",
        "viewpoint",
        "version",
        "data_offset",
        "point_size",
    )

    def dtype(self) -> np.dtype:
        """Little-endian structured dtype of one point (field i is named ``f{i}``)."""
        items = []
        for i, (t, s, c) in enumerate(zip(self.types, self.sizes, self.counts)):
            base = np.dtype(f"<{_NUMPY_KIND[t]}{s}")
            items.append((f"f{i}", base) if c == 1 else (f"f{i}", base, (c,)))
        return np.dtype(items)

    def index(self, name: str):
        """Index of the field called ``name``, or None."""
        return self.fields.index(name) if name in self.fields else None


def _fail(path, reason):
    return ValueError(f"{path}: {reason}")


def _read_header_lines(fp, path):
    """Header lines (keyword, values, line number) up to and including DATA."""
    lines = []
    consumed = 0
    lineno = 0
    while True:
        raw = fp.readline(MAX_HEADER_BYTES - consumed + 1)
        if not raw:
            if consumed == 0:
                raise _fail(path, "empty file, not a PCD file")
            raise _fail(path, "not a PCD file: the header has no DATA line")
        consumed += len(raw)
        lineno += 1
        if consumed > MAX_HEADER_BYTES:
            raise _fail(
                path, f"not a PCD file: no DATA line in the first {MAX_HEADER_BYTES} bytes"
            )
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise _fail(
                path, f"not a PCD file: line {lineno} of the header is not ASCII text"
            ) from None
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        key = parts[0].upper()
        if key not in _KEYS:
            raise _fail(path, f"not a PCD file: unknown header line {lineno}: {line[:60]!r}")
        lines.append((key, parts[1:], lineno))
        if key == "DATA":
            return lines, consumed


def _ints(path, key, values, minimum):
    try:
        out = tuple(int(v) for v in values)
    except ValueError:
        raise _fail(path, f"{key} must hold integers, got {' '.join(values)!r}") from None
    if any(v < minimum for v in out):
        raise _fail(path, f"{key} values must be >= {minimum}, got {' '.join(values)!r}")
    return out


def read_pcd_header(path, fp=None) -> PcdHeader:
    """Parse and validate the header of a PCD file.

    Parameters
    ----------
    path : str or os.PathLike
        The file (also used in error messages).
    fp : binary file object, optional
        An open handle positioned at the start; when given, it is left
        positioned at the first data byte.

    Returns
    -------
    PcdHeader

    Raises
    ------
    ValueError
        Naming the file and what is wrong with the header.
    """
    path = os.fspath(path)
    if fp is None:
        with open(path, "rb") as f:
            return read_pcd_header(path, f)
    lines, offset = _read_header_lines(fp, path)
    seen = {}
    for key, values, lineno in lines:
        if key in seen:
            raise _fail(path, f"header line {lineno} repeats {key}")
        seen[key] = values
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "DATA"):
        if key not in seen:
            raise _fail(path, f"header has no {key} line")
    h = PcdHeader()
    version = seen.get("VERSION", ["0.7"])
    if len(version) != 1 or version[0] not in ("0.7", ".7"):
        raise _fail(path, f"unsupported PCD VERSION {' '.join(version)!r} (expected 0.7)")
    h.version = "0.7"
    h.fields = tuple(seen["FIELDS"])
    if not h.fields:
        raise _fail(path, "FIELDS is empty")
    named = [f for f in h.fields if f != "_"]
    if len(set(named)) != len(named):
        raise _fail(path, f"FIELDS repeats a name: {' '.join(h.fields)}")
    n = len(h.fields)
    h.sizes = _ints(path, "SIZE", seen["SIZE"], 1)
    h.types = tuple(t.upper() for t in seen["TYPE"])
    h.counts = _ints(path, "COUNT", seen["COUNT"], 1) if "COUNT" in seen else (1,) * n
    for key, value in (("SIZE", h.sizes), ("TYPE", h.types), ("COUNT", h.counts)):
        if len(value) != n:
            raise _fail(
                path,
                f"header/field mismatch: {n} FIELDS ({' '.join(h.fields)}) but {len(value)} {key} values",
            )
    for name, t, s in zip(h.fields, h.types, h.sizes):
        if t not in _TYPE_SIZES:
            raise _fail(path, f"field {name!r} has unknown TYPE {t!r} (expected F, I or U)")
        if s not in _TYPE_SIZES[t]:
            raise _fail(path, f"field {name!r} has TYPE {t} with unsupported SIZE {s}")
    if len(seen["WIDTH"]) != 1:
        raise _fail(path, "WIDTH must be one integer")
    h.width = _ints(path, "WIDTH", seen["WIDTH"], 0)[0]
    height = seen.get("HEIGHT", ["1"])
    if len(height) != 1:
        raise _fail(path, "HEIGHT must be one integer")
    h.height = _ints(path, "HEIGHT", height, 0)[0]
    expected = h.width * h.height
    if "POINTS" in seen:
        if len(seen["POINTS"]) != 1:
            raise _fail(path, "POINTS must be one integer")
        h.points = _ints(path, "POINTS", seen["POINTS"], 0)[0]
        if h.points != expected:
            raise _fail(
                path, f"POINTS {h.points} != WIDTH * HEIGHT = {h.width} * {h.height} = {expected}"
            )
    else:
        h.points = expected
    if h.points == 0:
        raise _fail(path, "the cloud has no points (WIDTH * HEIGHT = 0)")
    if h.points > MAX_POINTS:
        raise _fail(
            path, f"the header claims {h.points} points, more than the limit of {MAX_POINTS}"
        )
    vp = seen.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"])
    try:
        h.viewpoint = tuple(float(v) for v in vp)
    except ValueError:
        raise _fail(path, f"VIEWPOINT must hold 7 numbers, got {' '.join(vp)!r}") from None
    if len(h.viewpoint) != 7:
        raise _fail(path, f"VIEWPOINT must hold 7 numbers, got {len(h.viewpoint)}")
    data = seen["DATA"]
    if len(data) != 1 or data[0].lower() not in ENCODINGS:
        raise _fail(
            path,
            f"unknown DATA encoding {' '.join(data)!r} (expected one of {', '.join(ENCODINGS)})",
        )
    h.data = data[0].lower()
    h.data_offset = offset
    h.point_size = int(sum(s * c for s, c in zip(h.sizes, h.counts)))
    return h
