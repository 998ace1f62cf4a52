"""PCD reader/writer: parity with independent readers, exact round trips, bad files."""

import shutil
import struct
import subprocess
import tracemalloc

import numpy as np
import pytest

from clothgrasp_ros import OrganizedCloud
from clothgrasp_ros.io.pcd import MAX_POINTS, read_pcd, read_pcd_header, write_pcd

ENCODINGS = ("ascii", "binary", "binary_compressed")


# ---------------------------------------------------------------- independent reference reader
def _lzf_decompress_py(data: bytes, size: int) -> bytes:
    """Plain-Python LZF decoder (liblzf format), independent of the `lzf` module."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            out += data[i : i + ctrl + 1]
            i += ctrl + 1
        else:  # back reference
            length = ctrl >> 5
            ref = len(out) - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                length += data[i]
                i += 1
            ref -= data[i]
            i += 1
            for _ in range(length + 2):
                out.append(out[ref])
                ref += 1
    assert len(out) == size
    return bytes(out)


def _reference_read(path):
    """Header split + numpy + plain-Python LZF; x y z float32 and packed colour uint32 (N,)."""
    blob = open(path, "rb").read()
    header = {}
    pos = 0
    while True:
        end = blob.index(b"\n", pos)
        line = blob[pos:end].decode().strip()
        pos = end + 1
        if line.startswith("#") or not line:
            continue
        key, *vals = line.split()
        header[key] = vals
        if key == "DATA":
            break
    fields = header["FIELDS"]
    n = int(header["POINTS"][0])
    assert header["DATA"][0] == "binary_compressed" and header["SIZE"] == ["4"] * 4
    csize, usize = struct.unpack("<II", blob[pos : pos + 8])
    raw = _lzf_decompress_py(blob[pos + 8 : pos + 8 + csize], usize)
    cols = {f: np.frombuffer(raw, "<u4", n, 4 * n * k) for k, f in enumerate(fields)}
    xyz = np.stack([cols[a].view("<f4") for a in "xyz"], -1)
    return xyz, cols[fields[3]], int(header["HEIGHT"][0]), int(header["WIDTH"][0])


def _unpack(packed):
    return np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], -1).astype(np.uint8)


# ---------------------------------------------------------------- real data
def test_realdata_matches_open3d(realdata):
    o3d = pytest.importorskip("open3d")
    assert len(realdata) == 29
    for path in realdata:
        cloud = read_pcd(path)
        assert cloud.shape == (480, 640), path
        ref = o3d.io.read_point_cloud(
            str(path), remove_nan_points=False, remove_infinite_points=False
        )
        pts = np.asarray(ref.points).astype(np.float32).reshape(480, 640, 3)
        assert np.array_equal(cloud.xyz, pts, equal_nan=True), path
        colours = np.round(np.asarray(ref.colors) * 255).astype(np.uint8).reshape(480, 640, 3)
        assert np.array_equal(cloud.rgb, colours), path
        assert 0 < cloud.valid.sum() < cloud.valid.size


def test_realdata_bitwise_against_plain_python_lzf(realdata):
    # one rgb (float) file and one rgba (uint32) file, compared bit for bit
    for path in (realdata[0], next(p for p in realdata if p.name.endswith("_registered.pcd"))):
        xyz, packed, h, w = _reference_read(path)
        cloud = read_pcd(path)
        assert np.array_equal(cloud.xyz.reshape(-1, 3).view(np.uint32), xyz.view(np.uint32)), path
        assert np.array_equal(cloud.rgb.reshape(-1, 3), _unpack(packed)), path


def test_realdata_roundtrip_every_encoding(realdata, tmp_path):
    cloud = read_pcd(realdata[0])
    for enc in ENCODINGS:
        write_pcd(tmp_path / f"c_{enc}.pcd", cloud, enc)
        assert read_pcd(tmp_path / f"c_{enc}.pcd") == cloud, enc


# ---------------------------------------------------------------- round trips
def _random_cloud(rng, h, w, with_rgb, scale):
    xyz = (rng.standard_normal((h, w, 3)) * scale).astype(np.float32)
    xyz[rng.random((h, w)) < 0.2] = np.nan
    xyz[0, 0] = [np.float32(1e-30), np.float32(-3.4e38), np.float32(0.1)]
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8) if with_rgb else None
    return OrganizedCloud(xyz=xyz, rgb=rgb)


@pytest.mark.parametrize("enc", ENCODINGS)
@pytest.mark.parametrize("h,w", [(7, 5), (1, 33), (2, 1)])
@pytest.mark.parametrize("with_rgb", [True, False])
def test_roundtrip_exact(tmp_path, enc, h, w, with_rgb):
    rng = np.random.default_rng(h * 100 + w + with_rgb)
    for scale in (1e-4, 1.0, 1e4):
        cloud = _random_cloud(rng, h, w, with_rgb, scale)
        write_pcd(tmp_path / "c.pcd", cloud, enc)
        back = read_pcd(tmp_path / "c.pcd")
        assert back == cloud
        assert back.shape == (h, w)
        assert (back.rgb is None) == (not with_rgb)
        # bit-exact, NaN payload aside
        ok = cloud.valid
        assert np.array_equal(back.xyz[ok].view(np.uint32), cloud.xyz[ok].view(np.uint32))


def test_incompressible_binary_compressed(tmp_path):
    rng = np.random.default_rng(3)
    cloud = OrganizedCloud(xyz=rng.standard_normal((1, 40, 3)).astype(np.float32))
    write_pcd(tmp_path / "c.pcd", cloud, "binary_compressed")
    assert read_pcd(tmp_path / "c.pcd") == cloud


def test_write_rejects_bad_arguments(tmp_path):
    cloud = OrganizedCloud(xyz=np.zeros((1, 2, 3), np.float32))
    with pytest.raises(ValueError, match="encoding"):
        write_pcd(tmp_path / "c.pcd", cloud, "lzma")
    with pytest.raises(TypeError, match="cloud"):
        write_pcd(tmp_path / "c.pcd", np.zeros((1, 2, 3)))


# ---------------------------------------------------------------- hand-built files
def _pcd(fields, sizes, types, counts, width, height, data, body, points=None, extra=""):
    points = width * height if points is None else points
    head = (
        f"# comment\nVERSION 0.7\nFIELDS {fields}\nSIZE {sizes}\nTYPE {types}\nCOUNT {counts}\n"
        f"WIDTH {width}\nHEIGHT {height}\n{extra}VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n"
    )
    return head.encode() + body


def test_field_order_extra_fields_count_and_padding(tmp_path):
    # rgba (uint32) first, an extra count-3 field, a padding field, x as float64
    n = 6
    rng = np.random.default_rng(1)
    dt = np.dtype(
        [
            ("rgba", "<u4"),
            ("normal", "<f4", (3,)),
            ("z", "<f4"),
            ("_", "u1", (2,)),
            ("x", "<f8"),
            ("y", "<f4"),
            ("label", "<i2"),
        ]
    )
    rec = np.zeros(n, dt)
    rec["x"] = rng.standard_normal(n)
    rec["y"] = rng.standard_normal(n)
    rec["z"] = rng.standard_normal(n)
    rec["z"][2] = np.nan
    rec["rgba"] = rng.integers(0, 2**32, n, dtype=np.uint32)
    rec["label"] = -7
    body = rec.tobytes()
    blob = _pcd(
        "rgba normal z _ x y label",
        "4 4 4 1 8 4 2",
        "U F F U F F I",
        "1 3 1 2 1 1 1",
        3,
        2,
        "binary",
        body,
    )
    (tmp_path / "a.pcd").write_bytes(blob)
    cloud = read_pcd(tmp_path / "a.pcd")
    assert cloud.shape == (2, 3)
    want = np.stack([rec["x"].astype(np.float32), rec["y"], rec["z"]], -1).reshape(2, 3, 3)
    assert np.array_equal(cloud.xyz, want, equal_nan=True)
    assert np.array_equal(cloud.rgb.reshape(-1, 3), _unpack(rec["rgba"]))

    # the same points, binary_compressed (field-major) and ascii
    import lzf

    raw = b"".join(np.ascontiguousarray(rec[name]).tobytes() for name in dt.names)
    comp = lzf.compress(raw) or raw
    assert len(comp) < len(raw)
    blob = _pcd(
        "rgba normal z _ x y label",
        "4 4 4 1 8 4 2",
        "U F F U F F I",
        "1 3 1 2 1 1 1",
        3,
        2,
        "binary_compressed",
        struct.pack("<II", len(comp), len(raw)) + comp,
    )
    (tmp_path / "b.pcd").write_bytes(blob)
    assert read_pcd(tmp_path / "b.pcd") == cloud
    lines = []
    for r in rec:
        vals = (
            [str(int(r["rgba"]))] + [repr(float(v)) for v in r["normal"]] + [repr(float(r["z"]))]
        )
        vals += [str(int(v)) for v in r["_"]] + [
            repr(float(r["x"])),
            repr(float(r["y"])),
            str(int(r["label"])),
        ]
        lines.append("  ".join(vals))  # runs of spaces are legal
    blob = _pcd(
        "rgba normal z _ x y label",
        "4 4 4 1 8 4 2",
        "U F F U F F I",
        "1 3 1 2 1 1 1",
        3,
        2,
        "ascii",
        ("\n".join(lines) + "\n").encode(),
    )
    (tmp_path / "c.pcd").write_bytes(blob)
    assert read_pcd(tmp_path / "c.pcd") == cloud


def test_ascii_rgb_as_pcl_writes_it(tmp_path):
    # PCL writes a FLOAT32 rgb field in ascii as the uint32 of its bits; pypcd4 misreads this.
    packed = 0xFF0A141E  # alpha 255, r 10, g 20, b 30: as a float32 this is NaN
    blob = _pcd(
        "x y z rgb",
        "4 4 4 4",
        "F F F F",
        "1 1 1 1",
        2,
        1,
        "ascii",
        f"1 2 3 {packed}\nnan nan nan 4.2108e-39\n".encode(),
    )
    (tmp_path / "a.pcd").write_bytes(blob)
    cloud = read_pcd(tmp_path / "a.pcd")
    assert cloud.rgb[0, 0].tolist() == [10, 20, 30]
    bits = int(np.array(4.2108e-39, np.float32).view(np.uint32))
    assert cloud.rgb[0, 1].tolist() == [(bits >> 16) & 255, (bits >> 8) & 255, bits & 255]
    assert np.isnan(cloud.xyz[0, 1]).all() and cloud.xyz[0, 0].tolist() == [1, 2, 3]
    from pypcd4 import PointCloud

    pc = PointCloud.from_path(tmp_path / "a.pcd").pc_data
    assert (
        int(np.ascontiguousarray(pc["rgb"]).view(np.uint32)[0]) != packed
    )  # why pypcd4 is not used


def test_header_without_points_and_count(tmp_path):
    body = np.array([[1, 2, 3]], "<f4").tobytes()
    (tmp_path / "a.pcd").write_bytes(
        b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary\n" + body
    )
    cloud = read_pcd(tmp_path / "a.pcd")
    assert cloud.xyz.tolist() == [[[1, 2, 3]]] and cloud.rgb is None
    assert read_pcd_header(tmp_path / "a.pcd").points == 1


# ---------------------------------------------------------------- bad files
GOOD = ("x y z", "4 4 4", "F F F", "1 1 1")


def _bad(tmp_path, blob, match):
    path = tmp_path / "bad.pcd"
    path.write_bytes(blob)
    with pytest.raises(ValueError, match=match) as info:
        read_pcd(path)
    assert str(path) in str(info.value)
    return info.value


def test_truncated_binary(tmp_path):
    body = np.zeros((12, 3), "<f4").tobytes()
    _bad(tmp_path, _pcd(*GOOD, 4, 3, "binary", body[:-5]), "truncated binary data")


def test_truncated_binary_compressed(tmp_path):
    cloud = OrganizedCloud(xyz=np.arange(300, dtype=np.float32).reshape(10, 10, 3))
    write_pcd(tmp_path / "ok.pcd", cloud, "binary_compressed")
    blob = (tmp_path / "ok.pcd").read_bytes()
    _bad(tmp_path, blob[:-3], "truncated binary_compressed")
    _bad(
        tmp_path,
        blob[: blob.index(b"DATA binary_compressed\n") + 27],
        "truncated binary_compressed",
    )


def test_corrupt_binary_compressed_sizes(tmp_path):
    head = _pcd(*GOOD, 4, 1, "binary_compressed", b"")
    _bad(
        tmp_path,
        head + struct.pack("<II", 4, 47) + b"\x00abc",
        r"uncompressed size 47 != 4 points",
    )
    # a compressed stream that decodes short
    _bad(tmp_path, head + struct.pack("<II", 4, 48) + b"\x02abc", "corrupt binary_compressed")


def test_truncated_ascii(tmp_path):
    _bad(tmp_path, _pcd(*GOOD, 3, 1, "ascii", b"1 2 3\n4 5 6\n"), "truncated ascii|holds 6 values")
    _bad(tmp_path, _pcd(*GOOD, 2, 1, "ascii", b"1 2 3\n4 5 6 7 8 9\n"), "holds 9 values")
    _bad(tmp_path, _pcd(*GOOD, 2, 1, "ascii", b"1 2 3\n4 five 6\n"), "field 'y'")


def test_header_field_mismatch(tmp_path):
    body = np.zeros((2, 3), "<f4").tobytes()
    _bad(tmp_path, _pcd("x y z", "4 4", "F F F", "1 1 1", 2, 1, "binary", body), "mismatch.*SIZE")
    _bad(
        tmp_path,
        _pcd("x y z", "4 4 4", "F F F F", "1 1 1", 2, 1, "binary", body),
        "mismatch.*TYPE",
    )
    _bad(tmp_path, _pcd("x y z", "4 4 4", "F F F", "1 1", 2, 1, "binary", body), "mismatch.*COUNT")
    _bad(tmp_path, _pcd("x y z", "4 4 3", "F F F", "1 1 1", 2, 1, "binary", body), "SIZE 3")
    _bad(tmp_path, _pcd("x y z", "4 4 4", "F F Q", "1 1 1", 2, 1, "binary", body), "unknown TYPE")
    _bad(tmp_path, _pcd("x x z", "4 4 4", "F F F", "1 1 1", 2, 1, "binary", body), "repeats")
    _bad(tmp_path, _pcd("x y z", "4 4 4", "F F F", "1 1 3", 2, 1, "binary", body), "COUNT 3")


def test_unknown_encoding(tmp_path):
    _bad(tmp_path, _pcd(*GOOD, 1, 1, "binary_lzma", b"\0" * 12), "unknown DATA encoding")


def test_missing_fields(tmp_path):
    body = np.zeros((2, 2), "<f4").tobytes()
    _bad(tmp_path, _pcd("x y", "4 4", "F F", "1 1", 2, 1, "binary", body), "missing field 'z'")


def test_points_not_width_times_height(tmp_path):
    body = np.zeros((6, 3), "<f4").tobytes()
    _bad(tmp_path, _pcd(*GOOD, 3, 2, "binary", body, points=5), r"POINTS 5 != WIDTH \* HEIGHT")


def test_unsupported_version_and_unknown_line(tmp_path):
    body = np.zeros((1, 3), "<f4").tobytes()
    _bad(
        tmp_path,
        _pcd(*GOOD, 1, 1, "binary", body).replace(b"VERSION 0.7", b"VERSION 0.5"),
        "VERSION",
    )
    _bad(tmp_path, _pcd(*GOOD, 1, 1, "binary", body, extra="COLOUR red\n"), "unknown header line")


@pytest.mark.parametrize("enc", ENCODINGS)
@pytest.mark.parametrize("width,height", [(100_000, 100_000), (2_000_000, 40)])
def test_huge_claim_does_not_allocate(tmp_path, enc, width, height):
    head = _pcd("x y z rgb", "4 4 4 4", "F F F F", "1 1 1 1", width, height, enc, b"")
    body = (
        struct.pack("<II", 1000, min(width * height * 16, 2**32 - 1)) + b"\0" * 1000
        if enc == "binary_compressed"
        else b"\0" * 1000
    )
    path = tmp_path / "huge.pcd"
    path.write_bytes(head + body)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as info:
            read_pcd(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(path) in str(info.value)
    assert (
        width * height > MAX_POINTS
        or "truncated" in str(info.value)
        or "cannot expand" in str(info.value)
    )
    assert peak < 1 << 20, peak  # far below the claimed 16 * W * H bytes


def test_not_a_pcd(tmp_path):
    _bad(tmp_path, b"", "empty file")
    _bad(tmp_path, b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4, "not a PCD")
    _bad(tmp_path, b"hello world\nthis is text\n", "not a PCD")
    _bad(tmp_path, b"VERSION 0.7\nFIELDS x y z\n", "no DATA line")
    _bad(tmp_path, b"# only a comment\n" + b"a" * (2 << 20), "not a PCD")


def test_missing_file_is_oserror(tmp_path):
    with pytest.raises(OSError):
        read_pcd(tmp_path / "nope.pcd")


# ---------------------------------------------------------------- PCL's own reader and writer
PCL_CONVERT = shutil.which("pcl_convert_pcd_ascii_binary")


def _pcl_convert(src, dst, mode):
    """PCL 1.13 reads src and writes dst: mode 0 ascii, 1 binary, 2 binary_compressed."""
    subprocess.run(
        [PCL_CONVERT, str(src), str(dst), str(mode)], check=True, capture_output=True, timeout=120
    )


@pytest.mark.skipif(PCL_CONVERT is None, reason="PCL tools not installed")
def test_pcl_writes_we_read(realdata, tmp_path):
    src = realdata[2]
    ours = read_pcd(src)
    for mode in (0, 1, 2):
        _pcl_convert(src, tmp_path / f"pcl{mode}.pcd", mode)
        theirs = read_pcd(tmp_path / f"pcl{mode}.pcd")
        assert np.array_equal(theirs.rgb, ours.rgb), mode  # ascii rgb is PCL's uint32 integer
        if mode:
            assert theirs == ours, mode
        else:  # PCL's ascii keeps fewer digits than float32 needs
            assert np.array_equal(theirs.valid, ours.valid)
            assert np.allclose(theirs.xyz[ours.valid], ours.xyz[ours.valid], rtol=1e-6, atol=0)


@pytest.mark.skipif(PCL_CONVERT is None, reason="PCL tools not installed")
@pytest.mark.parametrize("enc", ENCODINGS)
def test_pcl_reads_what_we_write(tmp_path, enc):
    cloud = _random_cloud(np.random.default_rng(11), 6, 7, True, 1.0)
    write_pcd(tmp_path / "ours.pcd", cloud, enc)
    _pcl_convert(tmp_path / "ours.pcd", tmp_path / "pcl.pcd", 1)
    assert read_pcd(tmp_path / "pcl.pcd") == cloud
