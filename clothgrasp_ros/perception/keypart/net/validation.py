"""The validation figures of a training epoch (:func:`.training.train_net`): torch needed."""

from __future__ import annotations

from typing import Optional

import numpy as np

from .channels import CLASSES, KEYPART_CLASSES
from .detector import best_region, config_fallback, garment_answer, min_region_px

__all__ = ["answer_of"]


def answer_of(y: np.ndarray) -> Optional[str]:
    """The key-part label of a label image (its key-part class with the most pixels), or None."""
    counts = [np.count_nonzero(y == CLASSES.index(k)) for k in KEYPART_CLASSES]
    return KEYPART_CLASSES[int(np.argmax(counts))] if max(counts) > 0 else None


def _split(out):
    """(pixel scores, garment scores or None) of the net's output."""
    return out if isinstance(out, tuple) else (out, None)


def _evaluate(net, Xn, Y, G, weights, config, batch):
    """(loss, key-part IoU, answers right, garments right or nan) on the held-out samples."""
    # torch: the learn extra, training only
    import torch
    import torch.nn.functional as F

    if len(Xn) == 0:
        return float("nan"), float("nan"), float("nan"), float("nan")
    net.eval()
    loss, inter, union, right = 0.0, np.zeros(3), np.zeros(3), 0
    g_right, g_count = 0, 0
    # the area as seen (no plane: as at 1 m): the cache keeps no table distance
    min_area = min_region_px(config.net_min_area_px, Y.shape[1:])
    fallback_area = min_region_px(config.net_fallback_min_area_px, Y.shape[1:])
    with torch.no_grad():
        for i in range(0, len(Xn), batch):
            xb, yb = torch.from_numpy(Xn[i : i + batch]), torch.from_numpy(Y[i : i + batch])
            z, gz = _split(net(xb))
            loss += float(F.cross_entropy(z, yb.long(), weight=weights, reduction="sum"))
            prob = torch.softmax(z, 1).numpy()
            gprob = torch.softmax(gz, 1).numpy() if gz is not None else [None] * len(prob)
            for p, y, gp, g in zip(prob, Y[i : i + batch], gprob, G[i : i + batch]):
                arg = p.argmax(0)
                for j, k in enumerate(range(2, len(CLASSES))):
                    inter[j] += np.count_nonzero((arg == k) & (y == k))
                    union[j] += np.count_nonzero((arg == k) | (y == k))
                found = best_region(
                    p,
                    config.net_min_confidence,
                    min_area,
                    merge=config.net_region == "keypart",
                )
                found = garment_answer(found, gp, config.net_garment_head)
                if found is None:
                    found = config_fallback(p, gp, config, fallback_area)
                right += (found[0] if found else None) == answer_of(y)
                if gp is not None and g >= 0:
                    g_right += int(np.argmax(gp)) == int(g)
                    g_count += 1
    present = union > 0
    iou = float((inter[present] / union[present]).mean()) if present.any() else float("nan")
    garments = g_right / g_count if g_count else float("nan")
    return loss / Y.size, iou, right / len(Xn), garments
