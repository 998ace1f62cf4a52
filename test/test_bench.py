"""``clothgrasp bench`` runs and writes the documented JSON keys (no timing is checked)."""

import json

import numpy as np

from clothgrasp_ros import cli
from clothgrasp_ros.io.pcd import write_pcd
from clothgrasp_ros.types import OrganizedCloud


def _tiny_frame(path, seed):
    # 96 x 128: a tilted table and a rippled garment with an opening
    rng = np.random.default_rng(seed)
    h, w = 96, 128
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    z = 1.0 + 0.0005 * (v - h / 2)
    ell = ((u - w / 2) / 40.0) ** 2 + ((v - h / 2) / 30.0) ** 2
    z = (
        z
        - np.where(ell < 1, 0.03 + 0.004 * np.sin(u / 4.0 + seed), 0.0)
        + np.where(ell < 0.15, 0.03, 0.0)
    )
    z = (z + rng.normal(0, 0.0005, z.shape)).astype(np.float32)
    f = 105.0
    xyz = np.stack([(u - w / 2) * z / f, (v - h / 2) * z / f, z], axis=-1).astype(np.float32)
    xyz[0, :5] = np.nan
    write_pcd(str(path), OrganizedCloud(xyz=xyz))
    return str(path)


def test_bench_json_keys(tmp_path, capsys):
    files = [_tiny_frame(tmp_path / f"f{i}.pcd", i) for i in range(2)]
    out = tmp_path / "bench.json"
    assert (
        cli.main(
            [
                "bench",
                *files,
                "--frames",
                "2",
                "--warmup",
                "0",
                "--naive",
                "--naive-frames",
                "1",
                "--startup-runs",
                "1",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    r = json.loads(out.read_text())
    assert {
        "machine",
        "files",
        "frames",
        "warmup",
        "startup_ms",
        "stages_ms",
        "total_ms",
        "fps",
        "memory_mib",
        "naive",
    } <= set(r)
    assert r["frames"] == 2 and r["files"] == files
    assert {"cpu", "cores", "load_average"} <= set(r["machine"])
    assert {"model_load", "warmup_call", "first_frame"} <= set(r["startup_ms"])
    # one fresh process timed to its first result, its phases within that time
    s = r["startup_ms"]
    assert len(s["process_runs"]) == 1 and s["process_to_first_result"] == s["process_runs"][0]
    phases = s["process_phases"]
    assert {"import", "detector", "read", "first_detect", "label"} <= set(phases)
    inside = sum(phases[k] for k in ("import", "detector", "read", "first_detect"))
    assert 0 < inside < s["process_to_first_result"]
    assert {"median", "p95", "mean", "max"} == set(r["total_ms"])
    assert all({"median", "p95"} <= set(v) for v in r["stages_ms"].values())
    assert {
        "peak_rss",
        "before_first_frame",
        "after_warmup",
        "end",
        "growth",
        "growth_second_half",
        "slope_kib_per_frame",
    } <= set(r["memory_mib"])
    if r["naive"] is not None:  # None when no tiny frame had a garment
        assert {"stages_ms", "total_ms", "fast_total_ms", "speedup"} <= set(r["naive"])
        assert set(r["naive"]["stages_ms"]) == {"normals", "entropy", "contour", "vesselness"}
    assert "frames/s" in capsys.readouterr().out


def test_bench_bad_arguments(capsys):
    assert cli.main(["bench", "--frames", "0"]) == 2
    assert "--frames" in capsys.readouterr().err
    assert cli.main(["bench", "--startup-runs", "-1"]) == 2
    assert "--startup-runs" in capsys.readouterr().err
    assert cli.main(["bench", "/nonexistent/x.pcd", "--frames", "1"]) == 2
