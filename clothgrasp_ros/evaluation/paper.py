"""The published numbers of Tables 1-3, for the "ours / paper" columns.

Source: J. Martínez and J. Ruiz-del-Solar, "Recognition of Grasp Points for
Clothes Manipulation under unconstrained Conditions", RoboCup 2017,
Springer (https://link.springer.com/chapter/10.1007/978-3-030-00308-1_29),
preprint arXiv:1706.06694.

Status of the values (checked 2026-12-13): the stored copies of the paper
that this project could search (the Springer chapter page and the arXiv /
ar5iv listings) hold the chapter's introduction only, not its results
section, so none of the table values could be read from them. Every value
below is therefore ``None`` -- "not found in the stored copies" -- and no
number has been guessed. Whoever has the PDF at hand fills them in (same
layout, percentages 0-100, IoUs 0-1) and sets ``PAPER_VALUES_FOUND = True``;
the tables and the JSON pick them up unchanged.

Layout (the one of the project's ``clothgrasp evaluate`` JSON, ``docs/design.md``):

* ``PAPER_TABLE1[true][predicted]``: key-part recognition confusion matrix in
  percent of the true row; rows NS, NTS, W (neck shirt, neck t-shirt, waist),
  columns NS, NTS, W, ND (no detection).
* ``PAPER_TABLE2[garment]``: ``mean_all`` (mean IoU over all grasp points)
  and ``mean_best`` (mean IoU of the best point) per garment class.
* ``PAPER_TABLE3[garment]``: ``one`` / ``both`` -- percent of samples with
  IoU > 0.5 for at least one point / for both points.
"""

from __future__ import annotations

import copy

__all__ = [
    "PAPER_CITATION",
    "PAPER_VALUES_FOUND",
    "PAPER_NOTE",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "paper_values",
]

PAPER_CITATION = (
    "J. Martinez, J. Ruiz-del-Solar, Recognition of Grasp Points for Clothes Manipulation "
    "under unconstrained Conditions, RoboCup 2017, Springer (arXiv:1706.06694)"
)

#: False while the values below are ``None`` (not found in the stored copies).
PAPER_VALUES_FOUND = False

PAPER_NOTE = "paper values not found in the stored copies of the paper (recorded as null)"

_T1_COLUMNS = ("NS", "NTS", "W", "ND")

# Table 1 -- key-part recognition, percent of each true row.
# not found in the stored copies
PAPER_TABLE1 = {row: {col: None for col in _T1_COLUMNS} for row in ("NS", "NTS", "W")}

# Table 2 -- grasp points, mean IoU of the 51 x 51 boxes.
# not found in the stored copies
PAPER_TABLE2 = {
    garment: {"mean_all": None, "mean_best": None} for garment in ("shirt", "tshirt", "pants")
}

# Table 3 -- grasp points, percent of samples with IoU > 0.5.
# not found in the stored copies
PAPER_TABLE3 = {garment: {"one": None, "both": None} for garment in ("shirt", "tshirt", "pants")}


def paper_values() -> dict:
    """A deep copy of the paper's tables, in the layout of the evaluate JSON.

    Returns
    -------
    dict
        ``{"table1": .., "table2": .., "table3": .., "citation": str,
        "found": bool, "note": str}``; cells the stored copies did not give
        are ``None``.
    """
    return {
        "table1": copy.deepcopy(PAPER_TABLE1),
        "table2": copy.deepcopy(PAPER_TABLE2),
        "table3": copy.deepcopy(PAPER_TABLE3),
        "citation": PAPER_CITATION,
        "found": PAPER_VALUES_FOUND,
        "note": "" if PAPER_VALUES_FOUND else PAPER_NOTE,
    }
