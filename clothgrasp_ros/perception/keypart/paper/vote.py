"""Which classified candidate is the key part (stage 7, after the k-NN of :mod:`.classifier`).

Several candidates may see the key part (Martínez & Ruiz-del-Solar, arXiv
1706.06694, Sec. 3.1): among those whose k-NN majority is a key part, the one
with the most votes for its label wins, then the smallest mean neighbour
distance (the paper's tie-break by summed distance, the votes being equal).
When no candidate's majority is a key part, the candidate with the most
votes for one key part is taken if it has at least ``min_votes`` of them
(``fallback_min_votes``; 0: no detection).
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from ...labels import NONE

__all__ = ["choose_candidate"]


def choose_candidate(
    labels: Sequence[str], votes, dist_sum, label_names: Sequence[str], min_votes: int = 0
) -> Optional[Tuple[int, str, float]]:
    """The winning row of a k-NN vote over candidates, or None.

    Parameters
    ----------
    labels : sequence of Q str
        Each candidate's k-NN label (``KeypartClassifier.predict_with_scores``), ``"none"`` for no
        key part.
    votes : (Q, L) int
        Per candidate and class (columns in the order of ``label_names``), its neighbours among the
        k.
    dist_sum : (Q, L) float
        Per candidate and class, the summed distance of those neighbours.
    label_names : sequence of L str
        The class of each column; every label in ``labels`` is one of them.
    min_votes : int >= 0
        Fallback threshold (see the module docstring); 0 turns the fallback off.

    Returns
    -------
    (row, label, score) or None
        ``row`` indexes the Q candidates, ``label`` is its key part and
        ``score`` the mean distance of that label's neighbours.  The smallest
        ``(-votes, mean distance)`` wins; on an exact tie the first row, and
        in the fallback the first column.  None when no row qualifies.

    Raises
    ------
    ValueError
        ``votes`` or ``dist_sum`` is not (Q, L), ``min_votes`` < 0, or a label is not in
        ``label_names``.
    """
    names = list(label_names)
    votes = np.asarray(votes)
    dist_sum = np.asarray(dist_sum, dtype=np.float64)
    shape = (len(labels), len(names))
    if votes.shape != shape:
        raise ValueError(
            f"votes must have shape {shape} (candidates, label_names), got {votes.shape}"
        )
    if dist_sum.shape != shape:
        raise ValueError(
            f"dist_sum must have shape {shape} (candidates, label_names), got {dist_sum.shape}"
        )
    if isinstance(min_votes, bool) or int(min_votes) != min_votes or min_votes < 0:
        raise ValueError(f"min_votes must be an integer >= 0, got {min_votes!r}")
    unknown = sorted({lab for lab in labels if lab not in names})
    if unknown:
        raise ValueError(f"labels {unknown} are not in label_names {names}")
    best = None  # ((-votes, mean distance), row, label)
    fallback = None
    for row, lab in enumerate(labels):
        if min_votes > 0:
            for col, name in enumerate(names):
                v = int(votes[row, col])
                if name == NONE or v < min_votes:
                    continue
                key = (-v, float(dist_sum[row, col]) / v)
                if fallback is None or key < fallback[0]:
                    fallback = (key, row, name)
        if lab == NONE:
            continue
        col = names.index(lab)
        v = int(votes[row, col])
        key = (-v, float(dist_sum[row, col]) / max(v, 1))
        if best is None or key < best[0]:
            best = (key, row, lab)
    won = best if best is not None else fallback
    if won is None:
        return None
    key, row, lab = won
    return row, lab, key[1]
