"""tools/net_region_rules.py: the rules' answers on hand-built records, and a dump of real scenes."""

import numpy as np
import pytest
from tool_loader import load_tool

from clothgrasp_ros.io.dataset import load_sample
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.generator import generate_dataset


@pytest.fixture(scope="module")
def tool():
    return load_tool("net_region_rules")


def _region(label, conf, area, dist=0.01, edge=0.1, empty=False):
    return dict(label=label, conf=conf, area=area, dist=dist, edge=edge, empty=empty, shares=[])


def test_the_most_confident_region_passing_the_thresholds_answers(tool):
    rec = dict(
        truth="neck_shirt",
        regions=[
            _region("waist", 0.95, 2000, dist=0.3),  # below 3000 px: not a candidate
            _region("neck_shirt", 0.7, 4000),
            _region("neck_tshirt", 0.65, 5000, dist=0.01),
        ],
    )
    assert tool.answer(rec, keep=lambda r: True) == ("loc", True)
    # at a lower area the waist, more confident and 30 cm away, answers
    assert tool.answer(rec, keep=lambda r: True, area=1500) == ("loc", False)
    # the right label but 6 cm away is not located
    rec["regions"][1]["dist"] = 0.06
    assert tool.answer(rec, keep=lambda r: True) == ("loc", False)


def test_rejection_and_the_rules_that_veto(tool):
    rec = dict(truth="none", solidity=0.98, regions=[_region("neck_tshirt", 0.8, 3500, edge=0.0)])
    assert tool.answer(rec, **tool.RULES["the detector (0.6, 3000 px)"]) == ("rej", False)
    inside = tool.RULES["a region touches the outline or an opening (edge >= 0.03)"]
    assert tool.answer(rec, **inside) == ("rej", True)
    convex = tool.RULES["no detection on a convex outline (solidity >= 0.97)"]
    assert tool.answer(rec, **convex) == ("rej", True)
    rec["solidity"] = 0.9
    assert tool.answer(rec, **convex) == ("rej", False)
    conflict = tool.RULES["no detection when a neck and a waist both stand (0.8, 1000 px)"]
    assert tool.answer(rec, **conflict) == ("rej", False)
    rec["regions"].append(_region("waist", 0.8, 1000))
    assert tool.answer(rec, **conflict) == ("rej", True)
    # an empty region (nothing of it on the garment) is no detection
    rec = dict(truth="none", regions=[_region("waist", 0.9, 5000, empty=True)])
    assert tool.answer(rec, keep=lambda r: True) == ("rej", True)


def test_the_garment_head_relabels_and_rejects(tool):
    region = dict(
        _region("waist", 0.8, 4000, dist=0.2),
        empty_neck=False, dist_neck=0.01, empty_waist=False, dist_waist=0.2,
    )  # fmt: skip
    shirt = dict(truth="neck_shirt", garment=[0.1, 0.7, 0.1, 0.1], regions=[region])
    assert tool.answer(shirt, keep=lambda r: True) == ("loc", False)  # head off: a waist
    label = tool.RULES["garment head: the key part of the most probable garment (label)"]
    # read as the shirt's neck, the region kept as a neck lies 1 cm from the label
    assert tool.answer(shirt, **label) == ("loc", True)
    assert tool.answer(shirt, **tool.RULES["garment head: both"]) == ("loc", True)
    textile = dict(truth="none", garment=[0.6, 0.2, 0.1, 0.1], regions=[region])
    assert tool.answer(textile, **label) == ("rej", False)
    assert tool.answer(textile, **tool.RULES["garment head: both"]) == ("rej", True)
    reject = tool.RULES["garment head: no detection for a textile (reject)"]
    assert tool.answer(textile, **reject) == ("rej", True)
    assert tool.answer(shirt, **reject) == ("loc", False)  # a garment: its own label
    # no head dumped (the bundled net): the regions' answer
    assert tool.answer(dict(shirt, garment=None), **label) == ("loc", False)


def test_dump_agrees_with_the_detector(tool, tmp_path):
    generate_dataset(str(tmp_path), count=4, seed=11, textiles=0.25, hidden=0.0)
    recs = tool.dump(str(tmp_path), None, {})
    assert len(recs) == 4
    assert [r["textile"] for r in recs] == [False, False, False, True]
    # three garments whose key part the net finds, a textile it rejects
    assert [tool.answer(r, keep=lambda r: True) for r in recs] == [("loc", True)] * 3 + [
        ("rej", True)
    ]
    det = GraspDetector(GraspDetector().config.replace(keypart_detector="net"))
    for rec in recs:
        for r in rec["regions"]:
            assert r["area"] >= tool.DUMP_MIN_AREA and 0.0 <= r["edge"] <= 1.0
            assert sum(r["shares"]) == pytest.approx(1.0)
        # the rule of the detector's thresholds gives the detector's answer
        s = load_sample(str(tmp_path / (rec["name"] + ".pcd")))
        d = det.detect(s.cloud)
        kind, ok = tool.answer(rec, keep=lambda r: True)
        if rec["truth"] == "none":
            assert ok == (d.label is None), rec["name"]
        else:
            best = [r for r in rec["regions"] if r["conf"] >= 0.6 and r["area"] >= 3000]
            assert (d.label is None) == (not best or max(best, key=lambda r: r["conf"])["empty"])


def test_a_widened_frame_keeps_the_cloud_and_the_answers(tool, tmp_path):
    generate_dataset(str(tmp_path), count=4, seed=11, textiles=0.25, hidden=0.0)
    s = load_sample(str(tmp_path / "synth_000000.pcd"))
    wide, (top, left) = tool.widened(s.cloud, 480, 832)
    assert (top, left) == (0, 96) and wide.shape == (480, 832)
    np.testing.assert_array_equal(wide.xyz[:, 96:736], s.cloud.xyz)
    assert np.isnan(wide.xyz[:, :96]).all() and np.isnan(wide.xyz[:, 736:]).all()
    np.testing.assert_array_equal(wide.rgb[:, :96], np.repeat(s.cloud.rgb[:, :1], 96, axis=1))
    with pytest.raises(ValueError, match="smaller than the frames"):
        tool.widened(s.cloud, 400, 832)
    recs = tool.dump(str(tmp_path), None, {}, (480, 832))
    assert [tool.answer(r, keep=lambda r: True) for r in recs] == [("loc", True)] * 3 + [
        ("rej", True)
    ]


def test_score_tells_textiles_from_hidden_key_parts(tool, tmp_path, capsys):
    recs = [
        dict(name="towel", truth="none", textile=True, regions=[]),  # rejected
        dict(name="rag", truth="none", textile=True, regions=[_region("waist", 0.9, 5000)]),
        dict(name="sweater", truth="none", textile=False, regions=[]),  # rejected
        dict(name="polo", truth="neck_shirt", textile=False, regions=[_region("neck_shirt", 0.9, 5000)]),
    ]  # fmt: skip
    got = [tool.answer(r, keep=lambda r: True) for r in recs]
    assert tool.rejected_split(recs, got) == " (textiles 1/2, hidden 1/1)"
    # a dump made before the field was recorded: no split
    old = [{k: v for k, v in r.items() if k != "textile"} for r in recs]
    assert tool.rejected_split(old, got) == ""
    tool.score({str(tmp_path / "real.json"): recs})
    out = capsys.readouterr().out
    assert "the detector (0.6, 3000 px): 3  (real 1/1 + 2/3 (textiles 1/2, hidden 1/1))" in out
