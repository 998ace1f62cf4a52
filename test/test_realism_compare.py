"""tools/realism_compare.py: the realism measures on two small sets, and the collar basin."""

import json
import pathlib

import pytest
from tool_loader import load_tool

from clothgrasp_ros.synth.generator import generate_dataset


def _tool():
    return load_tool("realism_compare")


def test_table_and_json_side_by_side(tmp_path):
    tool = _tool()
    a, b = tmp_path / "a", tmp_path / "b"
    generate_dataset(a, 2, 1)
    generate_dataset(b, 2, 2, textiles=0.5)
    js, md = tmp_path / "r.json", tmp_path / "r.md"
    argv = ["--set", f"ref={a}", "--set", f"x={b}", "--set", f"y={a}"]
    sheet = tmp_path / "sheet.png"
    assert tool.main(argv + ["--json", str(js), "--markdown", str(md), "--sheet", str(sheet)]) == 0
    import cv2

    img = cv2.imread(str(sheet))
    assert img.shape[0] > 3 * 300 and img.shape[1] == 6 * 200  # three blocks of one row
    doc = json.loads(js.read_text())
    assert set(doc["summary"]) == {"ref", "x", "y"}
    for key, _, _ in tool.MEASURES:
        s = doc["summary"]["ref"][key]
        assert s["frames"] == 2 and s["p25"] <= s["median"] <= s["p75"], key
    # a garment stands above the table; a set is closest to itself
    assert doc["summary"]["ref"]["height_median"]["median"] > 0.002
    table = md.read_text().splitlines()
    assert len(table) in (2 + len(tool.MEASURES), 3 + len(tool.MEASURES))  # + the basin row
    assert all(line.rstrip(" |").endswith("y") for line in table[2 : 2 + len(tool.MEASURES)])


def test_bad_set_is_one_line_error(tmp_path, capsys):
    assert _tool().main(["--set", f"a={tmp_path / 'missing'}"]) == 2
    assert "not a folder" in capsys.readouterr().err


@pytest.mark.realdata
def test_real_frames_measured(realdata, tmp_path):
    tool = _tool()
    labels = pathlib.Path(__file__).resolve().parents[1] / "data" / "realdata_labels"
    rows = tool.measure_set(realdata[0].parent, labels, limit=2)
    assert len(rows) == 2 and all(r["garment_px"] > 1000 for r in rows)


def _cloud(height):
    """An organized cloud 1 m above a table, the cloth ``height`` (H, W) metres above it."""
    import numpy as np

    from clothgrasp_ros.types import CameraIntrinsics, OrganizedCloud

    cam = CameraIntrinsics()
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    z = (1.0 - height).astype(np.float32)
    return OrganizedCloud(xyz=cam.backproject(u, v, z), rgb=None, intrinsics=cam)


def test_collar_basin_finds_the_ring_around_the_neck():
    import numpy as np

    tool = _tool()
    yy, xx = np.mgrid[0:480, 0:640]
    garment = (abs(xx - 320) < 200) & (abs(yy - 240) < 150)
    r = np.hypot(xx - 400, yy - 200)
    ring = (r > 25) & (r < 40)
    height = np.where(garment, 0.008, 0.0) + np.where(ring, 0.02, 0.0)
    plane = np.array([0.0, 0.0, -1.0, 1.0])  # height above the table, toward the camera
    around = [[360, 160], [440, 160], [440, 240], [360, 240]]
    elsewhere = [[150, 300], [200, 300], [200, 350], [150, 350]]
    b = tool.collar_basin(_cloud(height), garment, around, plane)
    assert b["on_collar"] and b["basin_px"] > 1500 and b["basin_depth_mm"] > 15
    assert not tool.collar_basin(_cloud(height), garment, elsewhere, plane)["on_collar"]
    # an open ring (a collar lying flat, broken on one side) holds no basin
    broken = ring & ~((xx > 400) & (abs(yy - 200) < 8))
    flat = np.where(garment, 0.008, 0.0) + np.where(broken, 0.02, 0.0)
    assert tool.collar_basin(_cloud(flat), garment, around, plane)["basin_px"] == 0
