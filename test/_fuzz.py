"""Seeded fuzz cases for the PCD reader (shared by test_fuzz_pcd.py and test_fuzz_cli.py).

Every generator returns a list of ``(family, name, data bytes)``.  The base
files are small (32 x 24 points) so the whole suite stays fast: synthetic
clouds made here and crops of the real frames (``realdata`` fixture).
"""

from __future__ import annotations

import os
import re
import struct
import tempfile

import numpy as np

from clothgrasp_ros.io.pcd import read_pcd, write_pcd
from clothgrasp_ros.types import OrganizedCloud

ENCODINGS = ("ascii", "binary", "binary_compressed")
H, W = 24, 32
HUGE = ("4294967296", "100000000000", "99999999999999999999999", "2147483647", "4294967295")


# -- base clouds -------------------------------------------------------------
def synthetic_cloud(rng, with_rgb=True, nan_fraction=0.1) -> OrganizedCloud:
    """A tilted plane with a bump, some NaN holes; (24, 32)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    z = 1.0 + 0.002 * u + 0.05 * np.exp(-((u - 16) ** 2 + (v - 12) ** 2) / 40.0)
    xyz = np.stack([(u - W / 2) * z / 525.0, (v - H / 2) * z / 525.0, z], -1).astype(np.float32)
    xyz[rng.random((H, W)) < nan_fraction] = np.nan
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8) if with_rgb else None
    return OrganizedCloud(xyz=xyz, rgb=rgb)


def special_clouds():
    """NaN / Inf everywhere and in single coordinates: (name, cloud) pairs (all valid files)."""
    out = []
    base = synthetic_cloud(np.random.default_rng(1), nan_fraction=0.0)
    for name, value in (("nan", np.nan), ("inf", np.inf), ("-inf", -np.inf)):
        for comp in ("all", "x", "y", "z"):
            xyz = base.xyz.copy()
            if comp == "all":
                xyz[:] = value
            else:
                xyz[..., "xyz".index(comp)] = value
            out.append((f"{name}_{comp}", OrganizedCloud(xyz=xyz, rgb=base.rgb)))
    xyz = base.xyz.copy()
    r = np.random.default_rng(2).random((H, W, 3))
    xyz[r < 0.2] = np.nan
    xyz[(r >= 0.2) & (r < 0.3)] = np.inf
    xyz[(r >= 0.3) & (r < 0.35)] = -np.inf
    xyz[(r >= 0.35) & (r < 0.4)] = np.float32(3.4e38)
    xyz[(r >= 0.4) & (r < 0.45)] = np.float32(1e-45)
    out.append(("mixed_specials", OrganizedCloud(xyz=xyz, rgb=base.rgb)))
    out.append(("zeros", OrganizedCloud(xyz=np.zeros((H, W, 3), np.float32))))
    out.append(("one_point", OrganizedCloud(xyz=np.ones((1, 1, 3), np.float32))))
    return out


def crop_real(paths, count=3):
    """(name, cloud) 32 x 24 crops around the centre of a few real frames."""
    out = []
    for path in list(paths)[:: max(1, len(paths) // count)][:count]:
        cloud = read_pcd(path)
        r0, c0 = cloud.height // 2 - H // 2, cloud.width // 2 - W // 2
        rgb = None if cloud.rgb is None else cloud.rgb[r0 : r0 + H, c0 : c0 + W]
        out.append(
            (
                f"real_{os.path.basename(path)[:-4]}",
                OrganizedCloud(xyz=cloud.xyz[r0 : r0 + H, c0 : c0 + W].copy(), rgb=rgb),
            )
        )
    return out


def pcd_bytes(cloud, encoding) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "c.pcd")
        write_pcd(p, cloud, encoding=encoding)
        with open(p, "rb") as f:
            return f.read()


def rgba_u_binary(cloud) -> bytes:
    """``x y z rgba`` / ``F F F U`` binary, the layout of the real ``*_registered.pcd``."""
    h, w = cloud.shape
    header = (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgba\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
        f"WIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {w * h}\nDATA binary\n"
    ).encode()
    rec = np.zeros(h * w, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgba", "<u4")])
    for i, c in enumerate("xyz"):
        rec[c] = cloud.xyz.reshape(-1, 3)[:, i]
    rec["rgba"] = 0xFF102030
    return header + rec.tobytes()


def split_header(data: bytes):
    """(header lines as bytes incl. newline, data offset)."""
    lines, pos = [], 0
    while True:
        end = data.index(b"\n", pos) + 1
        lines.append(data[pos:end])
        pos = end
        if lines[-1].startswith(b"DATA"):
            return lines, pos


def _replace_line(data: bytes, key: bytes, new_values: bytes) -> bytes:
    lines, off = split_header(data)
    out = [
        (key + b" " + new_values + b"\n") if ln.split(b" ", 1)[0] == key else ln for ln in lines
    ]
    return b"".join(out) + data[off:]


def _drop_line(data: bytes, key: bytes) -> bytes:
    lines, off = split_header(data)
    return b"".join(ln for ln in lines if ln.split(b" ", 1)[0] != key) + data[off:]


# -- mutations ---------------------------------------------------------------
def truncations(tag, data):
    """Cut inside every header line, at the data start and through the data."""
    lines, off = split_header(data)
    cuts = {0, 1}
    pos = 0
    for ln in lines:
        cuts.update(
            {pos + 1, pos + len(ln) // 2, pos + len(ln) - 1}
        )  # inside each line, before its newline
        pos += len(ln)
    n = len(data) - off
    cuts.update(
        {
            off,
            off + 1,
            off + 4,
            off + 7,
            off + 8,
            off + 9,
            off + n // 4,
            off + n // 2,
            off + 3 * n // 4,
            len(data) - 2,
            len(data) - 1,
        }
    )
    return [("truncated", f"{tag}_cut{c}", data[:c]) for c in sorted(cuts) if 0 <= c < len(data)]


def header_flips(tag, data):
    """Every header key given wrong values: empty, zero, negative, text, float, huge, extra tokens."""
    lines, _ = split_header(data)
    out = []
    for ln in lines:
        parts = ln.split()
        if not parts or parts[0].startswith(b"#"):
            continue
        key, vals = parts[0], parts[1:]
        subs = [b"", b"0", b"-1", b"abc", b"1.5", b"nan", b"\xff\xfe"] + [
            h.encode() for h in HUGE[:2]
        ]
        subs.append(b" ".join(vals + vals))  # doubled
        subs.append(b" ".join(vals[:-1]))  # one missing
        for i, s in enumerate(subs):
            out.append(("header_flip", f"{tag}_{key.decode()}_{i}", _replace_line(data, key, s)))
        out.append(("header_flip", f"{tag}_{key.decode()}_dropped", _drop_line(data, key)))
        # lower case key, duplicated line
        out.append(
            (
                "header_flip",
                f"{tag}_{key.decode()}_lower",
                _replace_line(data, key, b" ".join(vals)).replace(
                    key + b" ", key.lower() + b" ", 1
                ),
            )
        )
        lines2, off = split_header(data)
        dup = [
            x for ln2 in lines2 for x in ((ln2, ln2) if ln2.split(b" ", 1)[0] == key else (ln2,))
        ]
        out.append(("header_flip", f"{tag}_{key.decode()}_dup", b"".join(dup) + data[off:]))
    out.append(("header_flip", f"{tag}_version_0.6", _replace_line(data, b"VERSION", b"0.6")))
    out.append(("header_flip", f"{tag}_data_unknown", _replace_line(data, b"DATA", b"binary_lz4")))
    out.append(
        ("header_flip", f"{tag}_unknown_line", data.replace(b"\nWIDTH", b"\nCOLOR red\nWIDTH", 1))
    )
    out.append(
        (
            "header_flip",
            f"{tag}_crlf",
            data[: split_header(data)[1]].replace(b"\n", b"\r\n") + data[split_header(data)[1] :],
        )
    )
    return out


def field_mutations(tag, data):
    """Wrong SIZE / TYPE / COUNT / FIELDS combinations."""
    out = []
    lines, _ = split_header(data)
    nf = len(next(ln for ln in lines if ln.startswith(b"FIELDS")).split()) - 1
    variants = {
        b"SIZE": [
            b"8 " * nf,
            b"2 " * nf,
            b"1 " * nf,
            b"3 " * nf,
            b"16 " * nf,
            b"4 " * (nf - 1) + b"8",
            b"0 " * nf,
            b"4294967296 " * nf,
        ],
        b"TYPE": [
            b"U " * nf,
            b"I " * nf,
            b"X " * nf,
            b"f " * nf,
            b"F " * (nf - 1) + b"D",
            b"FF " * nf,
        ],
        b"COUNT": [
            b"2 " * nf,
            b"0 " * nf,
            b"1 " * (nf - 1) + b"3",
            b"3 " + b"1 " * (nf - 1),
            b"1000000000 " * nf,
            b"1 " * (nf - 1) + b"4294967296",
        ],
        b"FIELDS": [
            b"x y z" + b" w" * (nf - 3),
            b"a b c" + b" d" * (nf - 3),
            b"x x z" + b" rgb" * (nf - 3),
            b"_ _ _" + b" _" * (nf - 3),
            b"z y x" + b" rgb" * (nf - 3),
            b"x y z" + b" rgba" * (nf - 3),
            b"normal_x y z" + b" rgb" * (nf - 3),
        ],
    }
    for key, subs in variants.items():
        for i, s in enumerate(subs):
            out.append(
                ("fields", f"{tag}_fld_{key.decode()}_{i}", _replace_line(data, key, s.strip()))
            )
    return out


def size_mismatches(tag, data):
    """WIDTH * HEIGHT != POINTS, and huge claimed sizes."""
    out = []
    for i, (w, h, p) in enumerate(
        [
            (W, H, W * H + 1),
            (W, H, W * H - 1),
            (W + 1, H, W * H),
            (W, H - 1, W * H),
            (W * H, 1, W * H),
            (1, W * H, W * H),
            (W * 2, H, W * H * 2),
            (W, H, 0),
            (0, H, 0),
            (W, 0, 0),
            (W // 2, H, W * H // 2),
        ]
    ):
        d = _replace_line(
            _replace_line(
                _replace_line(data, b"WIDTH", str(w).encode()), b"HEIGHT", str(h).encode()
            ),
            b"POINTS",
            str(p).encode(),
        )
        out.append(("size_mismatch", f"{tag}_whp{i}", d))
    for i, (w, h) in enumerate(
        [
            (100000, 100000),
            (10**8, 1),
            (10**8 - 1, 1),
            (1, 10**8),
            (65536, 65536),
            (4294967295, 4294967295),
            (50_000_000, 2),
            (10000, 9999),
        ]
    ):
        d = _replace_line(
            _replace_line(
                _replace_line(data, b"WIDTH", str(w).encode()), b"HEIGHT", str(h).encode()
            ),
            b"POINTS",
            str(w * h).encode(),
        )
        out.append(("huge", f"{tag}_huge{i}", d))
        out.append(("huge", f"{tag}_huge{i}_nopoints", _drop_line(d, b"POINTS")))
    return out


def compressed_lengths(tag, data):
    """binary_compressed: corrupt the compressed / uncompressed size words and the stream."""
    _, off = split_header(data)
    csize, usize = struct.unpack("<II", data[off : off + 8])
    body = data[off + 8 :]
    out = []
    pairs = [
        (0, usize),
        (1, usize),
        (csize - 1, usize),
        (csize + 1, usize),
        (2**32 - 1, usize),
        (csize, 0),
        (csize, 1),
        (csize, usize - 1),
        (csize, usize + 1),
        (csize, 2**32 - 1),
        (csize, usize * 2),
        (usize, csize),
        (0, 0),
        (2**31, 2**31),
        (csize, usize * 100),
        (8, usize),
    ]
    for i, (c, u) in enumerate(pairs):
        out.append(("compressed", f"{tag}_sizes{i}", data[:off] + struct.pack("<II", c, u) + body))
    rng = np.random.default_rng(len(data))
    for i in range(12):
        b = bytearray(body)
        for j in rng.integers(0, len(b), 1 + i):
            b[j] = int(rng.integers(0, 256))
        out.append(("compressed", f"{tag}_stream{i}", data[: off + 8] + bytes(b)))
    out.append(("compressed", f"{tag}_stream_zeros", data[: off + 8] + bytes(len(body))))
    out.append(("compressed", f"{tag}_stream_ff", data[: off + 8] + b"\xff" * len(body)))
    out.append(
        (
            "compressed",
            f"{tag}_stream_backref",  # back references before the start
            data[:off] + struct.pack("<II", 6, usize) + b"\xe0\xff\xff\xe0\xff\xff",
        )
    )
    return out


def byte_flips(tag, data, rng, n=12):
    """Random bytes overwritten anywhere in the file (header included)."""
    out = []
    _, off = split_header(data)
    for i in range(n):
        b = bytearray(data)
        where = rng.integers(0, off) if i % 2 == 0 else rng.integers(off, len(b))
        for j in range(1 + i % 4):
            b[min(len(b) - 1, where + j)] = int(rng.integers(0, 256))
        out.append(("byte_flip", f"{tag}_flip{i}", bytes(b)))
    return out


def garbage_cases(rng, valid_header: bytes):
    """Empty, random, text-like files and garbage after a valid header."""
    out = [
        ("garbage", "empty", b""),
        ("garbage", "newline", b"\n"),
        ("garbage", "nul", b"\x00" * 100),
        ("garbage", "comment_only", b"# .PCD v0.7\n" * 5),
        ("garbage", "png", b"\x89PNG\r\n\x1a\n" + bytes(200)),
        ("garbage", "ply", b"ply\nformat ascii 1.0\nelement vertex 1\nend_header\n0 0 0\n"),
        ("garbage", "json", b'{"file": "x.pcd"}\n'),
        ("garbage", "long_line", b"VERSION " + b"7" * (2 << 20)),
        ("garbage", "no_newline_header", b"VERSION 0.7 FIELDS x y z"),
        ("garbage", "data_only", b"DATA binary\n" + bytes(64)),
    ]
    for i in range(24):
        out.append(
            (
                "garbage",
                f"random{i}",
                rng.integers(0, 256, int(rng.integers(1, 3000)), dtype=np.uint8).tobytes(),
            )
        )
    for enc in ENCODINGS:
        hdr = re.sub(rb"DATA \w+", b"DATA " + enc.encode(), valid_header)
        for i in range(6):
            out.append(
                (
                    "garbage",
                    f"after_header_{enc}{i}",
                    hdr
                    + rng.integers(0, 256, int(rng.integers(0, 6000)), dtype=np.uint8).tobytes(),
                )
            )
        out.append(
            (
                "garbage",
                f"after_header_{enc}_text",
                hdr + b"1 2 3 4\n" * (H * W // 2) + b"x y z w\n",
            )
        )
        out.append(("garbage", f"after_header_{enc}_nothing", hdr))
    ascii_hdr = re.sub(rb"DATA \w+", b"DATA ascii", valid_header)
    for i, line in enumerate(
        [
            b"nan nan nan 0\n",
            b"inf -inf 1e999 0\n",
            b"1e-999 0x10 1_0 0\n",
            b"1 2 3\n",
            b"1 2 3 4 5\n",
            b"1 2 3 -4\n",
            b"1 2 3 4294967296\n",
            b"1 2 3 99999999999999999999\n",
            b"\xff\xfe\xfd 1 2 3\n",
            b"1,2,3,4\n",
            b"   1   2\t3  4  \n",
            b"\x001 2 3 4\n",
        ]
    ):
        out.append(("garbage", f"ascii_values{i}", ascii_hdr + line * (H * W)))
    return out


def all_cases(bases, seed=0):
    """Every fuzz case from the base files ``bases`` = [(tag, cloud)] plus the synthetic families."""
    rng = np.random.default_rng(seed)
    cases = []
    for tag, cloud in bases:
        for enc in ENCODINGS:
            data = pcd_bytes(cloud, enc)
            t = f"{tag}_{enc}"
            cases.append(("valid", t, data))
            cases += truncations(t, data)
            cases += byte_flips(t, data, rng)
            if enc == "binary_compressed":
                cases += compressed_lengths(t, data)
            if enc == "binary":
                cases += header_flips(t, data)
                cases += field_mutations(t, data)
            cases += size_mismatches(t, data)
    return cases


def synthetic_cases(seed=0):
    rng = np.random.default_rng(seed)
    bases = [
        ("syn_rgb", synthetic_cloud(rng)),
        ("syn_xyz", synthetic_cloud(rng, with_rgb=False, nan_fraction=0.5)),
    ]
    cases = all_cases(bases, seed)
    for name, cloud in special_clouds():
        for enc in ENCODINGS:
            cases.append(("specials", f"{name}_{enc}", pcd_bytes(cloud, enc)))
    rgba = rgba_u_binary(bases[0][1])
    cases.append(("valid", "rgba_u_binary", rgba))
    cases += truncations("rgba_u_binary", rgba)
    cases += field_mutations("rgba_u_binary", rgba)
    data = pcd_bytes(bases[0][1], "binary")
    cases += garbage_cases(rng, data[: split_header(data)[1]])
    return cases


class Hang(Exception):
    """Raised inside :func:`alarm_guard` when the guarded block runs too long."""


class alarm_guard:
    """``with alarm_guard(2.0):`` raises :class:`Hang` in the block after 2 s (a hang guard, not a timer).

    The previous SIGALRM handler and timer (pytest-timeout's) are restored afterwards, less the
    time spent.
    """

    def __init__(self, seconds):
        self.seconds = float(seconds)

    def __enter__(self):
        import signal
        import time

        def _raise(signum, frame):
            raise Hang()

        self._t0 = time.monotonic()
        self._old_handler = signal.signal(signal.SIGALRM, _raise)
        self._old_timer = signal.setitimer(signal.ITIMER_REAL, self.seconds)
        return self

    def __exit__(self, *exc):
        import signal
        import time

        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, self._old_handler)
        delay, interval = self._old_timer
        if delay > 0:
            signal.setitimer(
                signal.ITIMER_REAL, max(delay - (time.monotonic() - self._t0), 1e-3), interval
            )
        return False
