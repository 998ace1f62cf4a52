"""Synthetic garment scenes: determinism, schema, geometric consistency of the labels."""

import filecmp
import json
import os

import cv2
import numpy as np
import pytest

from clothgrasp_ros.cli import main
from clothgrasp_ros.io.dataset import FORMAT, iter_dataset, list_samples, validate_meta
from clothgrasp_ros.synth.garments import GARMENT_CLASSES, make_garment
from clothgrasp_ros.synth.generator import SynthConfig, generate_dataset, make_sample, sample_seed
from clothgrasp_ros.synth.relief import fold_count


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "ds"
    generate_dataset(out, 6, 11, config=SynthConfig(folds="some"))
    return out


@pytest.fixture(scope="module")
def samples(dataset):
    return list(iter_dataset(dataset))


def test_same_seed_same_bytes_whatever_jobs(dataset, tmp_path):
    again = tmp_path / "again"
    generate_dataset(again, 4, 11, config=SynthConfig(folds="some"), jobs=2)
    names = sorted(os.listdir(again))
    assert len(names) == 12  # pcd, json, mask per sample
    for f in names:
        assert filecmp.cmp(dataset / f, again / f, shallow=False), f


def test_other_seed_other_scene(dataset, tmp_path):
    generate_dataset(tmp_path, 1, 12, config=SynthConfig(folds="some"))
    assert not filecmp.cmp(
        dataset / "synth_000000.pcd", tmp_path / "synth_000000.pcd", shallow=False
    )


def test_sample_seed_is_seedsequence_of_seed_and_index():
    expected = int(np.random.SeedSequence(entropy=5, spawn_key=(3,)).generate_state(1)[0])
    assert sample_seed(5, 3) == expected
    assert len({sample_seed(5, i) for i in range(50)}) == 50
    with pytest.raises(ValueError, match="seed"):
        sample_seed(-1, 0)


def test_classes_round_robin_and_schema(samples):
    assert [s.meta["class"] for s in samples] == list(GARMENT_CLASSES) * 2
    for s in samples:
        assert s.meta["format"] == FORMAT
        validate_meta(s.meta, s.name)
        assert s.cloud.shape == (480, 640) and s.cloud.rgb is not None
        assert s.mask is not None and s.mask.shape == (480, 640)
        assert s.meta["generator"]["seed"] == sample_seed(11, s.meta["generator"]["index"])
        assert s.meta["camera"] == {
            "fx": 525.0,
            "fy": 525.0,
            "cx": 319.5,
            "cy": 239.5,
            "width": 640,
            "height": 480,
        }


def test_mask_png_is_0_255_uint8(dataset):
    img = cv2.imread(str(dataset / "synth_000000_mask.png"), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint8 and set(np.unique(img)) <= {0, 255} and (img == 255).sum() > 5000


def test_grasp_points_in_image_on_garment_and_consistent(samples):
    for s in samples:
        cam = s.camera
        for gp in s.meta["grasp_points"]:
            u, v = gp["uv"]
            assert 0 <= u <= 639 and 0 <= v <= 479, (s.name, gp)
            # uv is the projection of xyz
            np.testing.assert_allclose(cam.project(np.array(gp["xyz"])), gp["uv"], atol=0.01)
            ui, vi = int(round(u)), int(round(v))
            win = s.mask[max(vi - 2, 0) : vi + 3, max(ui - 2, 0) : ui + 3]
            assert win.any(), (s.name, gp)
            if gp["visible"]:
                assert s.mask[vi, ui], (s.name, gp)
                pts = s.cloud.xyz[max(vi - 1, 0) : vi + 2, max(ui - 1, 0) : ui + 2].reshape(-1, 3)
                pts = pts[np.isfinite(pts).all(1)]
                assert len(pts) > 0
                # within sensor noise + quantisation at ~1 m
                assert np.linalg.norm(np.median(pts, 0) - gp["xyz"]) < 0.012, (s.name, gp)


def test_keypart_polygon_inside_garment_mask(samples):
    for s in samples:
        poly = np.round(np.array(s.meta["keypart"]["polygon_uv"]) * 16).astype(np.int32)
        img = np.zeros((480, 640), np.uint8)
        cv2.fillPoly(img, [poly.reshape(-1, 1, 2)], 1, shift=4)
        area = img.sum()
        assert area > 300, s.name
        assert (img.astype(bool) & s.mask).sum() >= 0.9 * area, s.name
        # a sensible size: 40 px to the waistband's full width
        span = np.ptp(np.array(s.meta["keypart"]["polygon_uv"]), axis=0).max()
        assert 40 <= span <= 320, (s.name, span)


def _hidden_sample():
    cfg = SynthConfig(folds="many", wrinkle="low")
    for i in range(40):
        cls = GARMENT_CLASSES[i % 3]
        cloud, meta, mask = make_sample(cls, sample_seed(7, i), cfg)
        if (
            any(not gp["visible"] for gp in meta["grasp_points"])
            and meta["generator"]["fold_overs"]
        ):
            return cloud, meta, mask
    pytest.fail("no sample with a hidden grasp point among 40 with many folds")


def test_visibility_agrees_with_rendered_depth(samples):
    cloud, meta, mask = _hidden_sample()
    checked = {True: 0, False: 0}
    for c, m in [(s.cloud, s.meta) for s in samples] + [(cloud, meta)]:
        for gp in m["grasp_points"]:
            ui, vi = int(round(gp["uv"][0])), int(round(gp["uv"][1]))
            z = c.depth[max(vi - 1, 0) : vi + 2, max(ui - 1, 0) : ui + 2]
            z = float(np.nanmedian(z))
            if gp["visible"]:
                assert abs(z - gp["xyz"][2]) < 0.008, (m["class"], gp, z)
            elif m["generator"]["fold_overs"]:
                assert z < gp["xyz"][2] - 0.003, (
                    m["class"],
                    gp,
                    z,
                )  # the fold lies in front of it
            checked[gp["visible"]] += 1
    assert checked[True] > 0 and checked[False] > 0


def test_garment_stands_above_the_table(samples):
    for s in samples:
        a, b, c, d = s.meta["table_plane"]
        h = s.cloud.xyz @ np.array([a, b, c]) + d
        on = s.mask & s.cloud.valid
        assert np.nanmedian(h[on]) > 0.004, s.name
        assert abs(np.nanmedian(h[~s.mask & s.cloud.valid])) < 0.002, s.name
        assert np.nanpercentile(h[on], 99) < 0.08, s.name


def test_garment_sizes_are_real():
    rng = np.random.default_rng(0)
    for cls, (lo, hi) in {
        "shirt": (0.68, 0.85),
        "tshirt": (0.62, 0.78),
        "pants": (0.93, 1.1),
    }.items():
        g = make_garment(cls, rng)
        rows = np.nonzero(g.cloth.any(1))[0]
        assert g.params["length"] >= lo and g.params["length"] <= hi
        assert g.keypart.any() and (g.keypart & ~g.cloth).sum() == 0
        assert rows.size * g.canvas.res > 0.5
    with pytest.raises(ValueError, match="cls"):
        make_garment("sock", rng)


def test_fold_count_levels():
    rng = np.random.default_rng(0)
    assert all(fold_count(rng, "none") == 0 for _ in range(20))
    assert all(fold_count(rng, 1.0) == 1 for _ in range(20))
    with pytest.raises(ValueError, match="folds"):
        fold_count(rng, "lots")
    with pytest.raises(ValueError, match="folds"):
        fold_count(rng, 1.5)


def test_cli_generates_and_previews(tmp_path, capsys):
    out = tmp_path / "cli"
    png = tmp_path / "sheet.png"
    assert (
        main(
            [
                "synth",
                "--out",
                str(out),
                "--count",
                "2",
                "--seed",
                "4",
                "--classes",
                "pants",
                "--wrinkle",
                "low",
                "--folds",
                "0.5",
                "--quiet",
                "--preview",
                str(png),
            ]
        )
        == 0
    )
    assert list_samples(out) == ["synth_000000", "synth_000001"]
    meta = json.loads((out / "synth_000001.json").read_text())
    assert meta["class"] == "pants" and meta["generator"]["wrinkle"] == "low"
    assert cv2.imread(str(png)) is not None
    png2 = tmp_path / "again.png"
    assert main(["synth", "--preview", str(png2), "--dataset", str(out), "--quiet"]) == 0
    assert png2.exists()


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--out", "X", "--folds", "lots"], "--folds"),
        (["--out", "X", "--count", "0"], "--count"),
        (["--out", "X", "--classes", "sock"], "classes"),
        ([], "--out"),
    ],
)
def test_cli_bad_arguments_exit_2(tmp_path, capsys, argv, word):
    argv = [a.replace("X", str(tmp_path / "o")) for a in argv]
    assert main(["synth", *argv, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert word in err and len(err.strip().splitlines()) == 1


def test_preview_draws_textiles_and_hidden_key_parts(tmp_path):
    """A textile (class none, no polygon, no grasp point) and a hidden key part on one sheet:
    the demo's `synth --preview` with the default textiles and hidden views."""
    out, png = tmp_path / "mix", tmp_path / "mix.png"
    argv = ["synth", "--out", str(out), "--count", "6", "--seed", "3", "--textiles", "0.4"]
    assert main([*argv, "--hidden", "0.4", "--quiet", "--preview", str(png)]) == 0
    metas = [json.loads((out / f"{n}.json").read_text()) for n in list_samples(out)]
    assert any(m["class"] == "none" for m in metas)
    assert any(m["class"] != "none" and not m["keypart"]["visible"] for m in metas)
    assert cv2.imread(str(png)) is not None
