"""Closed collars (``--closed-collars``): a shirt's neck opening hidden but for a slit."""

import filecmp
import json
import os

import numpy as np
import pytest

from clothgrasp_ros.cli import main
from clothgrasp_ros.synth.garments import PART_CODES, close_collar, make_garment
from clothgrasp_ros.synth.generator import SynthConfig, generate_dataset


def _shirt(seed=0):
    return make_garment("shirt", np.random.default_rng(seed))


def test_close_collar_leaves_a_slit_at_the_front_and_lowers_the_collar():
    for seed in range(6):
        g = _shirt(seed)
        before_open = g.opening.copy()
        collar = g.keypart & ~g.opening
        h_before = float(np.median(g.height[collar]))
        info = close_collar(g, np.random.default_rng([seed, 1]))
        X, Y = g.canvas.grid()
        # what stays open is a part of the old opening, at its front (largest y, toward the hem)
        assert g.opening.any() and not (g.opening & ~before_open).any()
        share = g.opening.sum() / before_open.sum()
        assert 0.0 < share < 0.5, share
        assert Y[g.opening].min() > Y[before_open].min() + 0.5 * np.ptp(Y[before_open])
        # the covered opening is collar now, at the lowered collar's height, not a cavity
        covered = before_open & ~g.opening & g.cloth
        assert (g.part[covered] == PART_CODES["band"]).all()
        assert np.median(g.height[covered]) > np.median(g.height[g.opening])
        assert float(np.median(g.height[collar & g.cloth])) < h_before
        assert 0.3 <= info["flat"] <= 0.8 and 0.1 <= info["slit"] <= 0.4
        # the key part and the grasp points stay on the cloth
        assert g.keypart.any() and not (g.keypart & ~g.cloth).any()
        for p in g.grasp_xy:
            c, r = np.round(g.canvas.to_cell([p])[0]).astype(int)
            assert g.cloth[r, c]


def test_fold_under_puts_the_collar_at_the_garment_edge():
    folded = 0
    for seed in range(12):
        g = _shirt(seed)
        top = make_garment("shirt", np.random.default_rng(seed))
        info = close_collar(g, np.random.default_rng([seed, 2]))
        if info["fold_under"] is None:
            assert g.cloth.sum() == top.cloth.sum()
            continue
        folded += 1
        X, Y = g.canvas.grid()
        # the cloth beyond the line across the collar's back is gone: nothing lies above the
        # collar's top any more (within the line's slant over the collar's width), and the
        # key part touches the silhouette's edge
        kp_top = Y[g.keypart].min()
        assert Y[g.cloth].min() > kp_top - 0.05
        assert g.cloth.sum() < top.cloth.sum()
        edge = g.keypart & ~np.roll(g.cloth, 1, axis=0)
        assert edge.any()
    assert folded >= 3  # half the time


def test_close_collar_refuses_what_is_not_a_shirt():
    with pytest.raises(ValueError, match="shirt"):
        close_collar(make_garment("pants", np.random.default_rng(0)), np.random.default_rng(0))


def test_only_the_closed_shirts_differ_from_the_default(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    generate_dataset(a, 9, 5, config=SynthConfig(folds="none"))
    generate_dataset(b, 9, 5, config=SynthConfig(folds="none", closed_collars=1.0))
    for name in sorted(os.listdir(a)):
        meta = json.loads((b / (name.split(".")[0].replace("_mask", "") + ".json")).read_text())
        closed = "closed_collar" in meta["generator"]
        assert closed == (meta["class"] == "shirt"), name
        assert filecmp.cmp(a / name, b / name, shallow=False) != closed, name


def test_closed_collars_checked():
    with pytest.raises(ValueError, match="closed_collars"):
        SynthConfig(closed_collars=1.5)


def test_cli_closed_collars(tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["synth", "--out", str(out), "--count", "1", "--classes", "shirt", "--quiet"]
    assert main([*argv, "--closed-collars", "1"]) == 0
    meta = json.loads((out / "synth_000000.json").read_text())
    assert set(meta["generator"]["closed_collar"]) == {"slit", "flat", "fold_under"}
    assert main([*argv, "--closed-collars", "2"]) == 2
    assert "--closed-collars" in capsys.readouterr().err
    assert main([*argv, "--closed-collars", "0.5", "--engine", "physics"]) == 2
    assert "--closed-collars" in capsys.readouterr().err
