"""Nets trained with different seeds, combined into one: ``clothgrasp train --seeds 0,1``.

Two nets of one recipe and two seeds differ on the training seeds' held-out
tenths by as much as any change measured on them (docs/accuracy.md: 203
against 194 of 248); the mean of their probabilities answers better than
either (207).  :func:`combine` writes such nets as one ONNX graph
(:func:`.unet.build_unet` with ``members``), whose outputs are the
logarithm of the members' mean probabilities, so the detector reads it as
any net (its softmax is that mean), at the cost of one forward pass per
member.  A fine-tuning (``--base``) fine-tunes each member as it was
trained, alone (:func:`split`), and combines them again: trained together
on the mean's loss, the two members of the bundled net, fine-tuned on the
real frames of the other capture sessions, rejected every frame of the
held-out one, its 4 collars too (docs/accuracy.md).  Training only (torch:
the ``learn`` extra).
"""

from __future__ import annotations

import json
from typing import Sequence

import numpy as np

from .channels import CLASSES, GARMENTS
from .model import META_KEY, append_metadata
from .unet import build_unet, export_onnx, load_onnx_weights

__all__ = ["combine", "split", "torch_net"]

#: What the members must share (their metadata's keys), so that one input feeds them all.
_SHARED = ("channels", "classes", "resolution", "mean", "std", "garments")


def _unet(meta: dict, members: int):
    """An untrained torch module of a net file's architecture (its metadata's), ``members`` of it."""
    arch = meta["arch"]
    head = len(GARMENTS) if meta.get("garments") else 0
    return build_unet(
        len(meta["channels"]), len(CLASSES), arch["widths"], arch.get("mid_dilation", (1, 1)),
        head, members,
    )  # fmt: skip


def torch_net(model):
    """The torch module of a :class:`.model.NetModel`, its weights read back from the file
    (:func:`.unet.load_onnx_weights`); a combined net's is an ensemble module."""
    net = _unet(model.meta, int(model.meta["arch"].get("members", 1)))
    load_onnx_weights(net, model.data)
    return net


def combine(nets: Sequence):
    """One :class:`.training.TrainedNet` of several trained nets' mean probabilities.

    Parameters
    ----------
    nets : sequence of TrainedNet
        At least two, of the same channels, classes, resolution, input
        normalisation (the same training samples give the same), garment head
        and widths (each net may be an ensemble itself: its members join).

    Returns
    -------
    TrainedNet
        Its metadata's ``arch`` has ``members``; ``trained`` lists each
        member's (with its last epoch's figures); its history is empty.

    Raises
    ------
    ValueError
        Fewer than two nets, or nets that differ in what they must share
        (naming it).
    """
    # torch: the learn extra, training only (not on the inference path)
    import torch

    from .trained import TrainedNet

    nets = list(nets)
    if len(nets) < 2:
        raise ValueError(f"combine: at least two nets, got {len(nets)}")
    metas = [n.model.meta for n in nets]
    first = metas[0]
    for i, meta in enumerate(metas[1:], 1):
        for key in _SHARED + ("arch",):
            a, b = first.get(key), meta.get(key)
            if key == "arch":
                a, b = ({k: v for k, v in m.items() if k != "members"} for m in (a, b))
            if key in ("mean", "std"):
                same = np.allclose(a, b, rtol=1e-6, atol=1e-7)
            else:
                same = a == b
            if not same:
                raise ValueError(f"combine: net {i} has another {key} ({b!r}) than net 0 ({a!r})")
    members = []
    for net in nets:
        module = torch_net(net.model)
        members.extend(module.members if hasattr(module, "members") else [module])
    ensemble = _unet(first, len(members))
    with torch.no_grad():
        for dst, src in zip(ensemble.members, members):
            dst.load_state_dict(src.state_dict())
    meta = dict(first)
    meta["arch"] = dict(first["arch"], members=len(members))
    meta["trained"] = {"members": [m.get("trained") for m in metas]}
    data = export_onnx(ensemble, len(first["channels"]), tuple(first["resolution"]))
    data = append_metadata(data, META_KEY, json.dumps(meta))
    # no history of its own: each member's is in its metadata (``trained``)
    return TrainedNet(data, [], nets[0].n_train, nets[0].n_val)


def split(model):
    """The members of a combined net, each a :class:`.model.NetModel` of its own.

    Parameters
    ----------
    model : NetModel
        A net whose metadata's ``arch`` has ``members`` (:func:`combine`).

    Returns
    -------
    list of NetModel
        Each with the ensemble's metadata but one member (``trained``: its own,
        when the ensemble lists it).

    Raises
    ------
    ValueError
        ``model`` is not a combined net.
    """
    # torch: the learn extra, training only
    from .model import NetModel

    arch = model.meta.get("arch", {})
    n = int(arch.get("members", 1))
    if n < 2:
        raise ValueError(f"{model.source}: not a combined net (no arch.members)")
    whole = torch_net(model)
    trained = (model.meta.get("trained") or {}).get("members") or [None] * n
    out = []
    for i, member in enumerate(whole.members):
        meta = dict(model.meta)
        meta["arch"] = {k: v for k, v in arch.items() if k != "members"}
        meta["trained"] = trained[i] if i < len(trained) else None
        data = export_onnx(member, len(model.channels), model.resolution)
        out.append(
            NetModel(append_metadata(data, META_KEY, json.dumps(meta)), f"{model.source}[{i}]")
        )
    return out
