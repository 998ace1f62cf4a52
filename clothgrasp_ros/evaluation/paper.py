"""The published numbers of Tables 1-3, for the "ours / paper" columns.

Source: J. Martínez and J. Ruiz-del-Solar, "Recognition of Grasp Points for
Clothes Manipulation under unconstrained Conditions", RoboCup 2017,
Springer (https://link.springer.com/chapter/10.1007/978-3-030-00308-1_29),
preprint arXiv:1706.06694.

Values: the paper's Tables 1-3 as published (Table 2's "mean all points" for
t-shirts is 0.07 as printed). Protocol of the paper: Table 1 on 100 real
Kinect images per class with a 60 / 40 split; Tables 2-3 on 40 images per
class whose key part was recognised and with a visible grasp point, a 51 px
square around each point, a point correct at IoU > 0.5.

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

#: True: every value below is the paper's.
PAPER_VALUES_FOUND = True

PAPER_NOTE = "the paper's values (real Kinect frames of its own dataset)"

_T1_COLUMNS = ("NS", "NTS", "W", "ND")

# Table 1 -- key-part recognition, percent of each true row (rows: truth).
PAPER_TABLE1 = {
    "NS": {"NS": 74.0, "NTS": 2.0, "W": 0.0, "ND": 24.0},
    "NTS": {"NS": 5.0, "NTS": 29.0, "W": 26.0, "ND": 40.0},
    "W": {"NS": 5.0, "NTS": 25.0, "W": 60.0, "ND": 10.0},
}

# Table 2 -- grasp points, mean IoU of the 51 x 51 boxes.
PAPER_TABLE2 = {
    "shirt": {"mean_all": 0.28, "mean_best": 0.57},
    "tshirt": {"mean_all": 0.07, "mean_best": 0.54},
    "pants": {"mean_all": 0.34, "mean_best": 0.65},
}

# Table 3 -- grasp points, percent of samples with IoU > 0.5 for one / both points.
PAPER_TABLE3 = {
    "shirt": {"one": 55.0, "both": 33.0},
    "tshirt": {"one": 48.0, "both": 29.0},
    "pants": {"one": 63.0, "both": 43.0},
}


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
        "note": PAPER_NOTE,
    }
