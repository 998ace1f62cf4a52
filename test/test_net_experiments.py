"""tools/net_experiments.py and tools/net_keypart_misses.py: their pieces on small inputs."""

import json

import numpy as np
import pytest
from tool_loader import load_tool


@pytest.fixture(scope="module")
def tool():
    return load_tool("net_experiments")


def test_subset_links_the_first_samples_with_all_their_files(tool, tmp_path):
    src = tmp_path / "data" / "phys"
    src.mkdir(parents=True)
    for i in range(4):
        for ext in (".pcd", ".json", "_mask.png", "_parts.png"):
            (src / f"synth_{i:06d}{ext}").write_text(str(i))
    (src / ".partial-synth_000004-1").mkdir()  # an unfinished sample is not counted
    dst = tool.subset(tmp_path / "data", "phys", 3)
    names = sorted(p.name for p in dst.iterdir())
    assert len(names) == 12 and names[0] == "synth_000000.json"
    assert not any("000003" in n for n in names)
    assert all((dst / n).resolve().parent == src.resolve() for n in names)
    assert tool.subset(tmp_path / "data", "phys", 3) == dst  # again: the same links


def _evaluate_json(path, located, rejected):
    d = {
        "localisation": {"rows": {"all": {"located": located, "samples": 10}}},
        "rejection": {
            "all": {"rejected": rejected, "samples": 5},
            "textiles": {"rejected": 1, "samples": 2},
            "hidden": {"rejected": rejected - 1, "samples": 3},
        },
        "table1": {"NS": {"NS": 50.0}, "NTS": {"NTS": None}, "W": {"W": 12.345}},
    }
    path.write_text(json.dumps(d))


def test_figures_and_summary_read_the_evaluate_json(tool, tmp_path):
    _evaluate_json(tmp_path / "a.phys_held.json", 7, 4)
    f = tool.figures(tmp_path / "a.phys_held.json")
    assert f["located"] == [7, 10] and f["rejected"] == [4, 5]
    assert f["textiles"] == [1, 2] and f["hidden"] == [3, 3]
    assert f["recognised_pct"] == {"NS": 50.0, "W": 12.3}  # no figure: left out
    rows = tool.summary(tmp_path, ["a"])
    assert list(rows["a"]) == ["phys_held"]
    assert tool.frac([7, 10]) == "7/10" and tool.frac(None) == "-"


def test_runs_see_the_same_number_of_examples(tool):
    for name, spec in tool.RUNS.items():
        if name == "mix":
            continue
        n = sum(count for _, count in spec["data"])
        assert abs(n * spec["epochs"] - tool.BUDGET) < n, name


def test_misses_polygon_mask_at_the_net_resolution():
    misses = load_tool("net_keypart_misses")
    m = misses.polygon_mask([[40, 40], [80, 40], [80, 80], [40, 80]], (480, 640), (160, 120))
    assert m.shape == (120, 160) and m.dtype == bool
    rows, cols = np.nonzero(m)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (10, 20, 10, 20)
