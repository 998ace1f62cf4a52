"""Which sample of a dataset shows what: garments round-robin, textiles and hidden key parts spread evenly."""

from __future__ import annotations

import numpy as np

from .garments import GARMENT_CLASSES
from .hidden import HIDDEN_KINDS
from .textiles import TEXTILE_KINDS

__all__ = ["sample_plan"]


def _spread(k: int, fraction: float) -> bool:
    """Whether item ``k`` of a sequence is one of an evenly spread ``fraction`` of it."""
    return int(np.floor((k + 1) * fraction + 1e-9)) > int(np.floor(k * fraction + 1e-9))


def sample_plan(count: int, classes=GARMENT_CLASSES, textiles: float = 0.0, hidden: float = 0.0):
    """What each sample of a dataset shows: ``[(kind, hidden), ...]``, one per index.

    Textiles take an evenly spread ``textiles`` share of the indices, their
    kinds round-robin (towel, napkin, blanket); the other indices are garments,
    ``classes`` round-robin as without textiles, and an evenly spread
    ``hidden / (1 - textiles)`` share of each class has its key part hidden,
    alternately by a fold and out of view. With both fractions 0 the plan is
    the classes round-robin (the datasets of earlier versions, byte for byte).

    Parameters
    ----------
    count : int
    classes : sequence of str
        Garment classes.
    textiles, hidden : float
        Shares of all samples, each in [0, 1), together below 1.

    Returns
    -------
    list of (str, str or None)
        ``kind`` (a garment class or a textile kind) and ``hidden``
        (None, ``"fold"`` or ``"view"``).
    """
    for name, f in (("textiles", textiles), ("hidden", hidden)):
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= f < 1.0:
            raise ValueError(f"{name} must be a fraction in [0, 1), got {f!r}")
    if textiles + hidden >= 1.0:
        raise ValueError(f"textiles + hidden must be below 1, got {textiles} + {hidden}")
    classes = list(classes)
    share = hidden / (1.0 - textiles)
    plan, n_tex, n_garment = [], 0, 0
    per_class = {c: 0 for c in classes}
    n_hidden = {c: 0 for c in classes}
    for i in range(int(count)):
        if _spread(i, textiles):
            plan.append((TEXTILE_KINDS[n_tex % len(TEXTILE_KINDS)], None))
            n_tex += 1
            continue
        cls = classes[n_garment % len(classes)]
        n_garment += 1
        how = None
        if _spread(per_class[cls], share):
            how = HIDDEN_KINDS[n_hidden[cls] % len(HIDDEN_KINDS)]
            n_hidden[cls] += 1
        per_class[cls] += 1
        plan.append((cls, how))
    return plan
