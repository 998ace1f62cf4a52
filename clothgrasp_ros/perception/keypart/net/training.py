"""Training the net on CPU: ``clothgrasp train --detector net`` (torch: the ``learn`` extra).

Each sample becomes an example (:mod:`.cache`: its channels and labels at
the net's resolution, cached); one sample in ten (by a hash of its name)
is held out for validation.  Training is a per-pixel cross-entropy with
class weights (the inverse square root of each class's pixel share, so the
small key parts count), Adam, on augmented examples (:mod:`.augment`),
deterministic for a seed on one thread.  After each epoch a checkpoint
(weights, optimiser, history) is written beside the cache, named by a hash
of the run's settings and samples, so running the same command again
resumes where an interrupted run stopped.  The validation figures per
epoch: the loss, the mean IoU of the key-part classes, and the share of
held-out samples whose answer (key part or none,
:func:`.detector.best_region`) is right.  With ``garment_head`` the net
also learns each sample's garment class (:data:`.channels.GARMENTS`, from
its ``class``): a cross-entropy on the whole image, weighed
:data:`GARMENT_LOSS_WEIGHT` beside the pixels' (and the share of held-out
samples whose garment it names right, per epoch).

``base``: a net to start from (a file, or ``"bundled"``): fine-tuning keeps
its architecture and input normalisation; ``train_layers`` (:data:`TRAIN_LAYERS`)
may keep its first layers as they are, learning only the later ones from a
robot's few frames.  ``teacher``: a net whose answers a net from scratch
learns beside the labels (:mod:`.distill`: one net of a combined net's accuracy).
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import List, Optional

import numpy as np
from tqdm import tqdm

from ...config import GraspDetectorConfig
from .augment import augment
from .cache import default_cache_dir, examples
from .channels import CHANNELS, CLASSES, GARMENTS, RESOLUTION
from .distill import DISTILL_WEIGHT, distill_loss, teacher_key, teacher_module
from .model import FORMAT, FORMAT_VERSION, META_KEY, append_metadata, as_net
from .trained import TrainedNet
from .unet import (
    DEFAULT_MID_DILATION,
    DEFAULT_WIDTHS,
    build_unet,
    export_onnx,
    load_onnx_weights,
)
from .validation import _evaluate, _split, answer_of

__all__ = [
    "TrainedNet",
    "train_net",
    "examples",
    "answer_of",
    "epoch_indices",
    "DEFAULT_EPOCHS",
    "MIN_EXAMPLES",
    "TRAIN_LAYERS",
]

#: Epochs of a training without ``epochs``.
DEFAULT_EPOCHS = 30
#: Least number of (augmented) examples a net trained from scratch sees by default.
MIN_EXAMPLES = 16000
#: Adam's learning rate of a net trained from scratch (the bundled net's).
LR_SCRATCH = 3e-3
#: Adam's learning rate of a fine-tuning (``base``): the session cross-validation's
#: (``tools/realdata_crossval_net.py``).  The rate from scratch undoes much of the base at
#: once: the bundled net continued at 3e-3 on engine version 7's and the procedural training
#: scenes read a validation loss of 0.335 after one epoch, where a net trained from scratch
#: on them ended at 0.151.
LR_FINE_TUNE = 1e-3
#: Weight of the garment head's loss (one cross-entropy per image) beside the pixels' (their
#: mean cross-entropy): about a third of it at the start, where the pixels' is larger.
GARMENT_LOSS_WEIGHT = 0.2
#: What a fine-tuning learns (``train_layers``), by the U-Net's modules (:mod:`.unet`):
#: ``all`` of them; ``decoder``: the levels up and the outputs, the encoder (the three
#: levels down and the 1/8 level, with the garment head's features) kept as the base's;
#: ``head``: only the 1 x 1 class scores and the garment head's linear layer.
TRAIN_LAYERS = {
    "all": None,
    "decoder": ("dec2", "dec1", "dec0", "head", "garment"),
    "head": ("head", "garment"),
}


def epoch_indices(train: np.ndarray, own=None, own_share: Optional[float] = None) -> np.ndarray:
    """The sample indices of one epoch (before shuffling).

    Parameters
    ----------
    train : (N,) bool
        The training samples (not held out).
    own : (N,) bool, optional
        A robot owner's own frames.
    own_share : float in (0, 1), optional
        Their share of the epoch: each own training sample is repeated
        ``round(own_share / (1 - own_share) * others / owns)`` times (at least once),
        the others once.  None, or no own or no other training sample: each once.

    Returns
    -------
    (M,) int64
        E.g. 20 own and 200 other samples at 0.5: the 200, then each own one 10 times.
    """
    idx = np.flatnonzero(np.asarray(train, bool))
    if own_share is None or own is None:
        return idx
    own = np.asarray(own, bool)
    mine, other = idx[own[idx]], idx[~own[idx]]
    if not len(mine) or not len(other):
        return idx
    reps = max(1, int(round(own_share / (1.0 - own_share) * len(other) / len(mine))))
    return np.concatenate([other, np.repeat(mine, reps)])


def _held_out(name: str) -> bool:
    return int(hashlib.sha1(name.encode()).hexdigest(), 16) % 10 == 0


def _class_weights(Y: np.ndarray, power: float) -> np.ndarray:
    counts = np.bincount(Y.ravel(), minlength=len(CLASSES)).astype(np.float64)
    share = np.maximum(counts / counts.sum(), 1e-4)
    w = share ** -float(power)
    return (w / w.min()).clip(max=50.0).astype(np.float32)


def train_net(
    samples,
    config: Optional[GraspDetectorConfig] = None,
    *,
    loader=None,
    base=None,
    jobs: int = 1,
    progress: bool = False,
    epochs: Optional[int] = None,
    seed: int = 0,
    batch_size: int = 8,
    lr: Optional[float] = None,
    widths=DEFAULT_WIDTHS,
    mid_dilation=DEFAULT_MID_DILATION,
    resolution=RESOLUTION,
    cache_dir: Optional[str] = None,
    threads: int = 1,
    weight_power: float = 0.5,
    channels=CHANNELS,
    own=None,
    own_share: Optional[float] = None,
    garment_head: bool = False,
    train_layers: str = "all",
    teacher=None,
    distill_weight: Optional[float] = None,
) -> TrainedNet:
    """Train the net on labelled samples (see the module docstring).

    Parameters
    ----------
    samples : list of str or Sample
        Sample PCD paths (read by ``loader``) or samples.
    config : GraspDetectorConfig, optional
        The scene stages' parameters and the thresholds of the validation answers.
    loader : callable, optional
        ``loader(path) -> Sample``; needed for paths.
    base : str or None
        A net file or ``"bundled"`` to fine-tune; None: start from random weights.
    jobs : int
        Processes for the scene stages of samples not yet cached (training itself runs
        in one, on ``threads`` torch threads).
    progress : bool
        tqdm bars on stderr: the scenes, then each epoch with its loss and validation.
    epochs : int, optional
        Default: 30, or, for a net trained from scratch on fewer than 534 training
        samples, as many as make :data:`MIN_EXAMPLES` examples (fewer did not learn:
        15 epochs of 91 physics scenes, about 170 steps, gave a validation key-part IoU
        of 0.002); a fine-tuning (``base``) keeps 30.
    seed, batch_size : int
        Training settings.
    lr : float, optional
        Adam's learning rate, cosine-decayed to 5 % over the epochs; default
        :data:`LR_SCRATCH` from scratch, :data:`LR_FINE_TUNE` with ``base``.
    widths : 4 ints
        The U-Net's widths (ignored with ``base``: the base's).
    mid_dilation : 2 ints
        Dilations at 1/8 resolution (:func:`.unet.build_unet`; ignored with ``base``).
    resolution : (width, height)
        Multiples of 8 (ignored with ``base``: the base's).
    cache_dir : str, optional
        Where examples and checkpoints are kept; default :func:`.cache.default_cache_dir`.
    threads : int
        torch threads (1: deterministic, and fair on shared cores).
    weight_power : float
        Class weights of the loss: each class's pixel share to the power ``-weight_power``,
        relative to the largest class's, at most 50 (0.5: the key parts, about 0.5 % of
        the pixels each, weigh about 11 times a table pixel; 1 made the net paint key parts
        two to four times their size on the tuning samples).
    channels : sequence of str
        The input channels, distinct names of :data:`.channels.CHANNELS` (ignored with
        ``base``: the base's); the cache keeps all of them, so a net of other channels
        reuses it.
    own : sequence of bool, optional
        Per sample (``samples``' order): True for a robot owner's own labelled frames,
        False for the synthetic scenes trained beside them (used with ``own_share``).
    own_share : float in (0, 1), optional
        The share of each epoch's examples that are the ``own`` samples: they are
        repeated (each time augmented anew) so that a few real frames beside hundreds of
        synthetic scenes, which keep what the base learnt from them, still weigh this
        much.  None: every training sample once an epoch.
    garment_head : bool
        A second output, the whole garment's class (:func:`.unet.build_unet`), learnt
        from the samples' ``class`` (ignored with ``base``: the base's).
    train_layers : str
        A fine-tuning's learnt layers, a key of :data:`TRAIN_LAYERS` (``all``; ``decoder``
        or ``head`` keep the rest of the base as it is); from scratch, ``all`` only.
    teacher : str or NetModel, optional
        A net file, ``"bundled"`` or a net whose answers a net from scratch learns beside
        the labels (:mod:`.distill`); its channels, resolution, input normalisation and
        garment head are the student's.
    distill_weight : float in [0, 1], optional
        The teacher's share of the loss (default :data:`.distill.DISTILL_WEIGHT`).

    Returns
    -------
    TrainedNet

    Raises
    ------
    ValueError
        No sample, samples given as paths without a loader, unknown channels,
        ``train_layers`` unknown or other than ``all`` without ``base``, a base or teacher
        net refused, or a teacher beside ``base``.
    """
    # torch: the learn extra, training only (not on the inference path)
    import torch
    import torch.nn.functional as F

    config = config or GraspDetectorConfig()
    samples = list(samples)
    if not samples:
        raise ValueError("train_net: no samples")
    if loader is None and any(isinstance(s, (str, os.PathLike)) for s in samples):
        raise ValueError("train_net: samples given as paths need a loader (path -> Sample)")
    if lr is not None and not (isinstance(lr, (int, float)) and 0 < float(lr) < 1):
        raise ValueError(f"lr must be a number in (0, 1), got {lr!r}")
    if epochs is not None and int(epochs) < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs!r}")
    if own_share is not None:
        if not (isinstance(own_share, (int, float)) and 0.0 < float(own_share) < 1.0):
            raise ValueError(f"own_share must be a number in (0, 1), got {own_share!r}")
        if own is None or len(own) != len(samples):
            raise ValueError(
                f"own_share needs own, one bool per sample ({len(samples)}), got "
                f"{None if own is None else len(own)}"
            )
        own = np.asarray(own, bool)
        if own.all() or not own.any():
            raise ValueError(
                "own_share needs both the own frames and other samples (e.g. a synthetic "
                "--dataset after the labelled frames)"
            )
    if train_layers not in TRAIN_LAYERS:
        raise ValueError(f"train_layers must be one of {list(TRAIN_LAYERS)}, got {train_layers!r}")
    if train_layers != "all" and base is None:
        raise ValueError(
            f"train_layers {train_layers!r} keeps a base net's layers: it needs base "
            "(a net from scratch learns all of them)"
        )
    cache_dir = cache_dir or default_cache_dir()
    base_net = teacher_net = None
    if teacher is not None:
        if base is not None:
            raise ValueError("teacher: a net from scratch learns from it (no base)")
        teacher_net = as_net(teacher)
        distill_weight = DISTILL_WEIGHT if distill_weight is None else distill_weight
        if not (isinstance(distill_weight, (int, float)) and 0 <= float(distill_weight) <= 1):
            raise ValueError(f"distill_weight must be a number in [0, 1], got {distill_weight!r}")
        resolution, channels = teacher_net.resolution, teacher_net.channels
        garment_head = bool(teacher_net.garments)
    if base is not None:
        base_net = as_net(base)
        if int(base_net.meta["arch"].get("members", 1)) > 1:
            # a combined net: each member fine-tuned alone, as it was trained, then combined
            # again (.ensemble); the same settings, each member its own checkpoint
            from .ensemble import combine, split

            kw = dict(loader=loader, jobs=jobs, progress=progress, epochs=epochs, seed=seed,
                      batch_size=batch_size, lr=lr, cache_dir=cache_dir, threads=threads,
                      weight_power=weight_power, own=own, own_share=own_share,
                      train_layers=train_layers)  # fmt: skip
            return combine([train_net(samples, config, base=m, **kw) for m in split(base_net)])
        widths = tuple(base_net.meta["arch"]["widths"])
        mid_dilation = tuple(base_net.meta["arch"].get("mid_dilation", (1, 1)))
        resolution = base_net.resolution
        channels = base_net.channels
        garment_head = bool(base_net.garments)
    garment_head = bool(garment_head)
    channels = tuple(channels)
    unknown = [c for c in channels if c not in CHANNELS]
    if not channels or unknown or len(set(channels)) != len(channels):
        raise ValueError(
            f"channels must be distinct names of {list(CHANNELS)}, got {list(channels)}"
        )
    pick = [CHANNELS.index(c) for c in channels]
    resolution = (int(resolution[0]), int(resolution[1]))
    names, X, Y, G = examples(samples, config, loader, resolution, cache_dir, progress, jobs)
    val = np.array([_held_out(n) for n in names])
    if val.all():
        val[:] = False  # too few samples to hold one out
    tr = ~val
    idx = epoch_indices(tr, own, own_share)
    if epochs is None:
        n_tr = max(int(tr.sum()), 1)
        epochs = (
            DEFAULT_EPOCHS
            if base_net is not None
            else max(DEFAULT_EPOCHS, -(-MIN_EXAMPLES // n_tr))
        )
    if lr is None:
        lr = LR_FINE_TUNE if base_net is not None else LR_SCRATCH
    given = base_net if base_net is not None else teacher_net
    if given is not None:
        mean, std = given.mean, given.std
    else:
        # per channel, so that no copy of the whole training set is made
        mean = np.array([X[tr, j].mean() for j in pick], np.float32)
        std = np.array([max(float(X[tr, j].std()), 1e-3) for j in pick], np.float32)
    norm = lambda a: (a[pick] - mean[:, None, None]) / std[:, None, None]  # noqa: E731
    Xv = np.ascontiguousarray([norm(x) for x in X[val]], np.float32).reshape(
        -1, len(pick), *X.shape[2:]
    )
    weights = torch.from_numpy(_class_weights(Y[tr], weight_power))

    torch.set_num_threads(int(threads))
    torch.manual_seed(int(seed))
    net = build_unet(
        len(channels), len(CLASSES), widths, mid_dilation,
        len(GARMENTS) if garment_head else 0,
    )  # fmt: skip
    if base_net is not None:
        load_onnx_weights(net, base_net.data)
    learnt = TRAIN_LAYERS[train_layers]
    for name, p in net.named_parameters():
        p.requires_grad_(learnt is None or name.split(".")[0] in learnt)
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=float(lr))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, int(epochs), eta_min=0.05 * lr)
    # The examples' content too, not only their names: datasets made again (another engine
    # version, other settings) keep their sample names, and a checkpoint of the old ones must
    # not be resumed (a 1000-scene dataset's 1.2 GB hash in about a second).
    content = hashlib.sha1(np.ascontiguousarray(X).data)
    content.update(np.ascontiguousarray(Y).data)
    run = {
        "names": names,
        "examples": content.hexdigest(),
        "seed": int(seed),
        "epochs": int(epochs),
        "batch": int(batch_size),
        "lr": float(lr),
        "weight_power": float(weight_power),
        "widths": list(widths),
        "mid_dilation": [int(v) for v in mid_dilation],
        "resolution": list(resolution),
        "channels": list(channels),
        "base": hashlib.sha1(base_net.data).hexdigest() if base_net is not None else None,
    }
    if own_share is not None:  # (only then: the runs of before keep their checkpoints' names)
        run["epoch_samples"] = np.bincount(idx, minlength=len(names)).tolist()
    if train_layers != "all":  # (the same)
        run["train_layers"] = train_layers
    if garment_head:  # (the same)
        run["garment_head"] = True
        run["garments"] = hashlib.sha1(G.tobytes()).hexdigest()
    if teacher_net is not None:  # (the same)
        run["teacher"], run["distill_weight"] = teacher_key(teacher_net), float(distill_weight)
        teacher_torch = teacher_module(teacher_net)
    run_key = hashlib.sha1(json.dumps(run, sort_keys=True).encode()).hexdigest()
    ckpt = os.path.join(cache_dir, f"run-{run_key}.pt")
    history: List[dict] = []
    start = 0
    if os.path.isfile(ckpt):
        state = torch.load(ckpt, weights_only=False)
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        history, start = state["history"], state["epoch"]
    bar = tqdm(range(start, int(epochs)), desc="epochs", unit="epoch", disable=not progress)
    bns = [m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    for epoch in bar:
        net.train()
        if base_net is not None:
            for m in bns:
                m.eval()  # fine-tuning: the base's (folded) normalisation is kept
        rng = np.random.default_rng([int(seed), epoch])
        order = rng.permutation(idx)
        total, count = 0.0, 0
        for i in range(0, len(order), int(batch_size)):
            batch = [augment(X[j], Y[j], rng) for j in order[i : i + int(batch_size)]]
            xb = torch.from_numpy(np.stack([norm(b[0]) for b in batch]).astype(np.float32))
            yb = torch.from_numpy(np.stack([b[1] for b in batch]).astype(np.int64))
            z, gz = _split(net(xb))
            gb = torch.from_numpy(G[order[i : i + int(batch_size)]])
            if teacher_net is not None:
                with torch.no_grad():
                    t_out = teacher_torch(xb)
                loss = distill_loss(z, gz, t_out, yb, gb, weights, distill_weight,
                                    GARMENT_LOSS_WEIGHT)  # fmt: skip
            else:
                loss = F.cross_entropy(z, yb, weight=weights)
            if teacher_net is None and gz is not None and bool((gb >= 0).any()):
                # the whole image's garment class (a sample of no known class left out)
                loss = loss + GARMENT_LOSS_WEIGHT * F.cross_entropy(gz, gb, ignore_index=-1)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(batch)
            count += len(batch)
        sched.step()
        v_loss, v_iou, v_ans, v_gar = _evaluate(
            net, Xv, Y[val], G[val], weights, config, int(batch_size)
        )
        history.append(
            {
                "epoch": epoch + 1,
                "loss": total / max(count, 1),
                "val_loss": v_loss,
                "val_iou": v_iou,
                "val_answers": v_ans,
            }
        )
        if garment_head:
            history[-1]["val_garments"] = v_gar
        bar.set_postfix(loss=f"{history[-1]['loss']:.3f}", val=f"{v_loss:.3f}", iou=f"{v_iou:.2f}",
                        right=f"{v_ans:.2f}",
                        **({"garments": f"{v_gar:.2f}"} if garment_head else {}))  # fmt: skip
        os.makedirs(cache_dir, exist_ok=True)
        tmp = ckpt + f".{os.getpid()}.tmp"
        torch.save(
            {"net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
             "history": history, "epoch": epoch + 1},
            tmp,
        )  # fmt: skip
        os.replace(tmp, ckpt)
    bar.close()
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "channels": list(channels),
        "classes": list(CLASSES),
        "resolution": list(resolution),
        "mean": [float(v) for v in mean],
        "std": [float(v) for v in std],
        **({"garments": list(GARMENTS)} if garment_head else {}),
        "arch": {
            "name": "unet3",
            "widths": [int(v) for v in widths],
            "mid_dilation": [int(v) for v in mid_dilation],
        },
        "trained": {
            "samples": int(tr.sum()),
            "held_out": int(val.sum()),
            "epochs": int(epochs),
            "seed": int(seed),
            "base": run["base"],
            **({"train_layers": train_layers} if train_layers != "all" else {}),
            **({"weight_power": float(weight_power)} if weight_power != 0.5 else {}),
            **(
                {"teacher": run["teacher"], "distill_weight": float(distill_weight)}
                if teacher_net is not None
                else {}
            ),  # fmt: skip
            "history": history[-1:] if history else [],
        },
    }
    data = append_metadata(export_onnx(net, len(channels), resolution), META_KEY, json.dumps(meta))
    return TrainedNet(data, history, int(tr.sum()), int(val.sum()))
