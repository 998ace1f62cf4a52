"""Nets of several seeds combined into one file (``clothgrasp train --seeds``; torch needed)."""

import json
import os
from types import SimpleNamespace

import numpy as np
import pytest

from clothgrasp_ros.io.dataset import load_sample
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart import detector as seam
from clothgrasp_ros.perception.keypart.net.channels import CHANNELS
from clothgrasp_ros.perception.keypart.net.model import META_KEY, read_metadata
from clothgrasp_ros.synth.generator import generate_dataset

pytest.importorskip("torch")


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    """Two nets with garment heads, seeds 0 and 1, one epoch on six procedural scenes."""
    from clothgrasp_ros.perception.keypart.net.training import train_net

    scenes = tmp_path_factory.mktemp("ensemble_scenes")
    generate_dataset(str(scenes), count=6, seed=11, textiles=0.2, hidden=0.2)
    paths = sorted(str(p) for p in scenes.glob("*.pcd"))
    cache = str(tmp_path_factory.mktemp("ensemble_cache"))
    kw = dict(loader=load_sample, epochs=1, batch_size=2, cache_dir=cache, garment_head=True)
    nets = [train_net(paths, GraspDetectorConfig(), seed=s, **kw) for s in (0, 1)]
    return nets, paths, cache


def test_the_combined_net_answers_the_mean_of_its_members(two):
    from clothgrasp_ros.perception.keypart.net.ensemble import combine

    nets, _, _ = two
    both = combine(nets)
    meta = json.loads(read_metadata(both.data)[META_KEY])
    assert meta["arch"]["members"] == 2 and len(meta["trained"]["members"]) == 2
    assert "2 nets (their mean)" in both.summary()
    x = np.random.default_rng(4).normal(size=(len(CHANNELS), 120, 160)).astype(np.float32)
    outs = [n.model.outputs(x) for n in nets]
    prob, garment = both.model.outputs(x)
    np.testing.assert_allclose(prob, (outs[0][0] + outs[1][0]) / 2, atol=1e-5)
    np.testing.assert_allclose(garment, (outs[0][1] + outs[1][1]) / 2, atol=1e-5)
    # an ensemble joins another net as its members: three, each weighed once
    three = combine([both, nets[0]])
    assert three.model.meta["arch"]["members"] == 3
    want = (outs[0][0] * 2 + outs[1][0]) / 3
    np.testing.assert_allclose(three.model.outputs(x)[0], want, atol=1e-5)


def test_nets_that_cannot_share_an_input_are_not_combined(two):
    from clothgrasp_ros.perception.keypart.net.ensemble import combine
    from clothgrasp_ros.perception.keypart.net.training import train_net

    nets, paths, cache = two
    with pytest.raises(ValueError, match="at least two nets, got 1"):
        combine(nets[:1])
    plain = train_net(paths, GraspDetectorConfig(), loader=load_sample, epochs=1, batch_size=2,
                      cache_dir=cache)  # fmt: skip
    with pytest.raises(ValueError, match="net 1 has another garments"):
        combine([nets[0], plain])


def test_a_combined_net_splits_back_and_is_fine_tuned_member_by_member(two, tmp_path):
    from clothgrasp_ros.perception.keypart.net.ensemble import combine, split
    from clothgrasp_ros.perception.keypart.net.training import train_net

    nets, paths, cache = two
    both = combine(nets)
    x = np.random.default_rng(5).normal(size=(len(CHANNELS), 120, 160)).astype(np.float32)
    members = split(both.model)
    for member, net in zip(members, nets):  # split undoes combine
        assert "members" not in member.meta["arch"] and member.garments
        for got, want in zip(member.outputs(x), net.model.outputs(x)):
            np.testing.assert_allclose(got, want, atol=1e-5)
    with pytest.raises(ValueError, match="not a combined net"):
        split(nets[0].model)
    kw = dict(loader=load_sample, epochs=1, batch_size=2, cache_dir=cache)
    tuned = train_net(paths[:3], GraspDetectorConfig(), base=both.model, **kw)
    assert tuned.model.meta["arch"]["members"] == 2 and tuned.model.garments
    # each member fine-tuned alone (deterministic on one thread), then combined
    alone = [train_net(paths[:3], GraspDetectorConfig(), base=m, **kw) for m in members]
    want = (alone[0].model.outputs(x)[0] + alone[1].model.outputs(x)[0]) / 2
    np.testing.assert_allclose(tuned.model.outputs(x)[0], want, atol=1e-5)
    assert not np.allclose(tuned.model.outputs(x)[0], both.model.outputs(x)[0], atol=1e-6)
    f = tmp_path / "both.onnx"
    both.save(f)
    det = seam.load_detector(GraspDetectorConfig(keypart_detector="net"), str(f))
    from clothgrasp_ros.perception.pipeline import GraspDetector

    frame = GraspDetector().prepare(load_sample(paths[0]).cloud)
    prob, garment = det.outputs(frame)
    assert np.allclose(prob.sum(axis=0), 1.0, atol=1e-5) and garment.shape == (4,)


def test_train_seeds_are_checked():
    from clothgrasp_ros.commands.train import _seeds

    def args(seeds, seed=None):
        return SimpleNamespace(seeds=seeds, seed=seed)

    assert _seeds(args(None), "net") is None
    assert _seeds(args("0,1"), "net") == [0, 1]
    for bad in ("0", "0,0", "a,b", ""):
        with pytest.raises(ValueError, match="--seeds must be two or more distinct"):
            _seeds(args(bad), "net")
    with pytest.raises(ValueError, match="--seeds and --seed"):
        _seeds(args("0,1", seed=3), "net")
    with pytest.raises(ValueError, match="keypart_detector 'paper' trains one model"):
        _seeds(args("0,1"), "paper")


def test_train_command_seeds_writes_one_net_of_their_mean(two, tmp_path, monkeypatch, capsys):
    from clothgrasp_ros import cli

    _, paths, cache = two
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    scenes = os.path.dirname(paths[0])
    out = tmp_path / "seeds.onnx"
    argv = ["train", "--detector", "net", "--dataset", scenes, "--out", str(out), "--quiet"]
    assert cli.main(argv + ["--epochs", "1", "--seeds", "0,1", "--garment-head"]) == 0
    captured = capsys.readouterr()
    printed = captured.out
    # six samples from scratch: a note that a fine-tuning is what few frames are for
    assert "trained from scratch on 6 samples" in captured.err and "--base bundled" in captured.err
    assert "seed 0:" in printed and "seed 1:" in printed and "2 nets (their mean)" in printed
    meta = json.loads(read_metadata(out.read_bytes())[META_KEY])
    assert meta["arch"]["members"] == 2 and meta["garments"]
    assert cli.main(argv + ["--seeds", "0,1", "--detector", "paper"]) == 2
    assert "trains one model (net only)" in capsys.readouterr().err
    assert cli.main(argv + ["--base", "bundled", "--garment-head"]) == 2
    assert (
        "--garment-head: a fine-tuning keeps its --base net's outputs" in capsys.readouterr().err
    )
