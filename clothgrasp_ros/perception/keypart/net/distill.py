"""A net trained on another net's answers: ``clothgrasp train --detector net --teacher NET``.

The bundled net is two nets' mean (:mod:`.ensemble`): better than either
member on the tuning tenths, at the cost of one forward pass per member.
Knowledge distillation (Hinton, Vinyals and Dean 2015, "Distilling the
knowledge in a neural network") trains one student net, from scratch, on
the teacher's per-pixel class probabilities beside the labels, so that one
forward pass gives what the mean of two does: on each augmented batch the
teacher (in eval mode, no gradient) gives its probabilities ``p_t``, and the
student's loss is

    (1 - a) * CE_w(student, labels) + a * KL_w(p_t || student)

where ``CE_w`` is the training's class-weighted cross-entropy and ``KL_w``
the Kullback-Leibler divergence of each pixel, weighed by the class weight
of its label and normalised as ``CE_w`` is (so the key parts, half a
percent of the pixels each, keep their weight in the soft term too).  A
garment head learns the same mixture of its label (where the sample has
one) and the teacher's garment probabilities.  The temperature is 1: the
teacher's mean of two is already a soft distribution.

The student reads the teacher's input: its channels, resolution, input
normalisation and garment head are the teacher's (its widths may differ).
Training only (torch and onnx: the ``learn`` extra).
"""

from __future__ import annotations

import hashlib

from .model import NetModel

__all__ = ["DISTILL_WEIGHT", "teacher_module", "distill_loss", "teacher_key"]

#: ``a`` of the loss (the module docstring) when none is given: the labels and the teacher
#: weigh the same.
DISTILL_WEIGHT = 0.5


def teacher_key(model: NetModel) -> str:
    """The teacher's identity in a run's checkpoint name: the SHA-1 of its file."""
    return hashlib.sha1(model.data).hexdigest()


def teacher_module(model: NetModel):
    """The teacher's torch module in eval mode, its weights frozen (:func:`.ensemble.torch_net`)."""
    # torch and onnx: the learn extra, training only
    from .ensemble import torch_net

    net = torch_net(model).eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def distill_loss(z, gz, teacher_out, yb, gb, weights, weight: float, garment_weight: float):
    """The student's loss of one batch (the module docstring).

    Parameters
    ----------
    z : (N, K, h, w) torch.Tensor
        The student's class scores (logits).
    gz : (N, G) torch.Tensor or None
        Its garment scores, None without a garment head.
    teacher_out : torch.Tensor or tuple
        The teacher's output on the same batch: class scores, and garment scores with a
        head (logits or log-probabilities: a combined net's are the log of its mean).
    yb : (N, h, w) int64 torch.Tensor
        The labels' class codes.
    gb : (N,) int64 torch.Tensor
        The samples' garment codes, -1 where unknown.
    weights : (K,) float32 torch.Tensor
        The class weights of the cross-entropy.
    weight : float in [0, 1]
        ``a``: the teacher's share of the loss.
    garment_weight : float
        The garment head's loss beside the pixels'.

    Returns
    -------
    torch.Tensor
        A scalar.
    """
    # torch: the learn extra, training only
    import torch
    import torch.nn.functional as F

    a = float(weight)
    tz, tg = teacher_out if isinstance(teacher_out, tuple) else (teacher_out, None)
    hard = F.cross_entropy(z, yb, weight=weights)
    kl = _kl(tz, z)  # (N, h, w)
    w = weights[yb]
    loss = (1.0 - a) * hard + a * (w * kl).sum() / w.sum()
    if gz is not None and tg is not None:
        g_soft = _kl(tg, gz).mean()
        known = gb >= 0
        g_hard = F.cross_entropy(gz, gb, ignore_index=-1) if bool(known.any()) else torch.zeros(())
        loss = loss + float(garment_weight) * ((1.0 - a) * g_hard + a * g_soft)
    return loss


def _kl(teacher, student):
    """KL(teacher || student) over dimension 1 of two score tensors (logits or log-probabilities)."""
    # torch: the learn extra, training only
    import torch.nn.functional as F

    log_t = F.log_softmax(teacher, 1)
    return (log_t.exp() * (log_t - F.log_softmax(student, 1))).sum(1)
