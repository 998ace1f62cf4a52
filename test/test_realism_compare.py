"""tools/realism_compare.py: the measures of issue 15, point 5, on two small sets."""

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
    assert tool.main(argv + ["--json", str(js), "--markdown", str(md)]) == 0
    doc = json.loads(js.read_text())
    assert set(doc["summary"]) == {"ref", "x", "y"}
    for key, _, _ in tool.MEASURES:
        s = doc["summary"]["ref"][key]
        assert s["frames"] == 2 and s["p25"] <= s["median"] <= s["p75"], key
    # a garment stands above the table; a set is closest to itself
    assert doc["summary"]["ref"]["height_median"]["median"] > 0.002
    table = md.read_text().splitlines()
    assert len(table) == 2 + len(tool.MEASURES)
    assert all(line.rstrip(" |").endswith("y") for line in table[2:])


def test_bad_set_is_one_line_error(tmp_path, capsys):
    assert _tool().main(["--set", f"a={tmp_path / 'missing'}"]) == 2
    assert "not a folder" in capsys.readouterr().err


@pytest.mark.realdata
def test_real_frames_measured(realdata, tmp_path):
    tool = _tool()
    labels = pathlib.Path(__file__).resolve().parents[1] / "data" / "realdata_labels"
    rows = tool.measure_set(realdata[0].parent, labels, limit=2)
    assert len(rows) == 2 and all(r["garment_px"] > 1000 for r in rows)
