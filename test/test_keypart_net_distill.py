"""One net trained on another net's answers (``clothgrasp train --teacher``; torch needed)."""

import json
import os

import numpy as np
import pytest

from clothgrasp_ros.io.dataset import load_sample
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.keypart.net.channels import CHANNELS
from clothgrasp_ros.perception.keypart.net.model import META_KEY, load_net, read_metadata
from clothgrasp_ros.synth.generator import generate_dataset

torch = pytest.importorskip("torch")


def _kl(p, q):
    return float((p * (np.log(p) - np.log(q))).sum())


def test_the_loss_mixes_the_labels_and_the_teacher_as_written():
    from clothgrasp_ros.perception.keypart.net.distill import distill_loss

    F = torch.nn.functional
    rng = np.random.default_rng(3)
    z = torch.from_numpy(rng.normal(size=(2, 5, 3, 4)).astype(np.float32))
    t = torch.from_numpy(rng.normal(size=(2, 5, 3, 4)).astype(np.float32))
    y = torch.from_numpy(rng.integers(0, 5, size=(2, 3, 4)))
    w = torch.tensor([1.0, 2.0, 5.0, 5.0, 5.0])
    g = torch.tensor([1, -1])
    hard = float(F.cross_entropy(z, y, weight=w))
    # a = 0: the training's weighted cross-entropy, whatever the teacher says
    assert float(distill_loss(z, None, t, y, g, w, 0.0, 0.2)) == pytest.approx(hard, rel=1e-6)
    # a = 1: each pixel's KL(teacher || student), weighed by its label's class weight
    p, q = (np.exp(v) / np.exp(v).sum(1, keepdims=True) for v in (t.numpy(), z.numpy()))
    wy = w.numpy()[y.numpy()]
    kls = np.array([[[_kl(p[n, :, i, j], q[n, :, i, j]) for j in range(4)] for i in range(3)]
                    for n in range(2)])  # fmt: skip
    soft = float((wy * kls).sum() / wy.sum())
    assert float(distill_loss(z, None, t, y, g, w, 1.0, 0.2)) == pytest.approx(soft, rel=1e-5)
    mixed = float(distill_loss(z, None, t, y, g, w, 0.25, 0.2))
    assert mixed == pytest.approx(0.75 * hard + 0.25 * soft, rel=1e-5)
    # a teacher that is the student: no soft loss; a combined net's log-probabilities count
    # as its logits do
    assert float(distill_loss(z, None, z, y, g, w, 1.0, 0.2)) == pytest.approx(0.0, abs=1e-6)
    logp = torch.log_softmax(t, 1)
    assert float(distill_loss(z, None, logp, y, g, w, 1.0, 0.2)) == pytest.approx(soft, rel=1e-5)
    # the garment head: its label where the sample has one, the teacher's probabilities
    gz = torch.tensor([[0.1, 2.0, -1.0, 0.5], [1.0, 0.0, 0.0, 3.0]])
    tg = torch.tensor([[0.0, 1.0, 0.0, 0.0], [2.0, 0.0, 1.0, 0.0]])
    pg, qg = (np.exp(v) / np.exp(v).sum(1, keepdims=True) for v in (tg.numpy(), gz.numpy()))
    g_soft = np.mean([_kl(pg[n], qg[n]) for n in range(2)])
    g_hard = float(F.cross_entropy(gz[:1], g[:1]))  # the second sample's class is unknown
    got = float(distill_loss(z, gz, (t, tg), y, g, w, 0.5, 0.2))
    want = 0.5 * hard + 0.5 * soft + 0.2 * (0.5 * g_hard + 0.5 * g_soft)
    assert got == pytest.approx(want, rel=1e-5)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("distill_scenes")
    generate_dataset(str(folder), count=6, seed=12, textiles=0.2, hidden=0.2)
    paths = sorted(str(p) for p in folder.glob("*.pcd"))
    return paths, str(tmp_path_factory.mktemp("distill_cache"))


def _waist_teacher():
    """A net of the bundled net's input that calls every pixel a waist and every garment pants."""
    from clothgrasp_ros.perception.keypart.net.ensemble import split
    from clothgrasp_ros.perception.keypart.net.model import NetModel, append_metadata
    from clothgrasp_ros.perception.keypart.net.unet import build_unet, export_onnx

    meta = dict(split(load_net())[0].meta, trained=None)
    net = build_unet(len(meta["channels"]), 5, meta["arch"]["widths"],
                     meta["arch"]["mid_dilation"], len(meta["garments"]))  # fmt: skip
    with torch.no_grad():
        for layer in (net.head, net.garment):
            layer.weight.zero_()
            layer.bias.zero_()
            layer.bias[-1] = 6.0  # waist; pants
    data = export_onnx(net, len(meta["channels"]), tuple(meta["resolution"]))
    return NetModel(append_metadata(data, META_KEY, json.dumps(meta)), "<waist teacher>")


def test_a_student_reads_its_teachers_input_and_learns_its_answers(scenes):
    from clothgrasp_ros.perception.keypart.net.distill import teacher_key
    from clothgrasp_ros.perception.keypart.net.training import examples, train_net

    paths, cache = scenes
    teacher = _waist_teacher()
    kw = dict(loader=load_sample, epochs=6, batch_size=2, cache_dir=cache, teacher=teacher,
              lr=0.05)  # fmt: skip
    student = train_net(paths, GraspDetectorConfig(), distill_weight=1.0, **kw)
    alone = train_net(paths, GraspDetectorConfig(), distill_weight=0.0, **kw)
    meta = json.loads(read_metadata(student.data)[META_KEY])
    # the teacher's input and outputs: channels, resolution, normalisation, garment head
    assert meta["channels"] == list(teacher.channels) and meta["garments"]
    assert tuple(meta["resolution"]) == teacher.resolution
    np.testing.assert_array_equal(np.float32(meta["mean"]), teacher.mean)
    np.testing.assert_array_equal(np.float32(meta["std"]), teacher.std)
    assert "members" not in meta["arch"]  # one net
    assert meta["trained"]["teacher"] == teacher_key(teacher)
    assert meta["trained"]["distill_weight"] == 1.0
    # taught by the teacher alone, the student calls the pixels and the garment what it
    # does (the teacher: 0.99 waist, 0.99 pants); taught by the labels alone (the same seed
    # and examples), its pixels are not waists
    _, X, _, _ = examples(paths, GraspDetectorConfig(), load_sample, teacher.resolution, cache)
    pick = [CHANNELS.index(c) for c in teacher.channels]
    for x in X:
        (p, g), (p0, _) = student.model.outputs(x[pick]), alone.model.outputs(x[pick])
        assert p[4].mean() > 0.95 and g[3] > 0.95
        assert p0[4].mean() < 0.1


def test_a_teacher_is_refused_where_it_cannot_teach(scenes, tmp_path, capsys):
    from clothgrasp_ros import cli
    from clothgrasp_ros.perception.keypart.net.training import train_net

    paths, cache = scenes
    kw = dict(loader=load_sample, epochs=1, batch_size=2, cache_dir=cache)
    with pytest.raises(ValueError, match="teacher: a net from scratch learns from it"):
        train_net(paths, GraspDetectorConfig(), base="bundled", teacher="bundled", **kw)
    for bad in (-0.1, 1.5, "half"):
        with pytest.raises(ValueError, match="distill_weight must be a number in"):
            train_net(paths, GraspDetectorConfig(), teacher="bundled", distill_weight=bad, **kw)
    argv = ["train", "--detector", "net", "--dataset", os.path.dirname(paths[0]),
            "--out", str(tmp_path / "s.onnx"), "--quiet", "--epochs", "1"]  # fmt: skip
    cases = [
        (["--teacher", "bundled", "--base", "bundled"], "--teacher and --base"),
        (["--teacher", "bundled", "--channels", "height"], "--teacher and --channels"),
        (["--teacher", "bundled", "--garment-head"], "--teacher and --garment-head"),
        (["--teacher", str(tmp_path / "nope.onnx")], "nope.onnx: teacher net file not found"),
        (["--distill-weight", "0.5"], "--distill-weight needs --teacher"),
        (["--teacher", "bundled", "--distill-weight", "2"], "--distill-weight must be in"),
    ]
    for extra, message in cases:
        assert cli.main(argv + extra) == 2, extra
        assert message in capsys.readouterr().err
    assert not (tmp_path / "s.onnx").exists()
