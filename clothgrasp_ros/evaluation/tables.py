"""Tables 1-3 in the paper's layout: Markdown (README) and plain text (terminal).

Every cell reads ``ours / paper``; ``n/a`` marks a paper value not available,
``-`` a cell of ours with no sample. The last columns give the counts each
cell averages.
"""

from __future__ import annotations

from typing import Optional

from . import metrics
from .paper import paper_values

__all__ = ["table_rows", "render_markdown", "render_text"]

_KEYPART_NAMES = {
    "NS": "NS (neck shirt)",
    "NTS": "NTS (neck t-shirt)",
    "W": "W (waist)",
    "none": "none (textile or hidden key part)",
}
_GARMENT_NAMES = {"shirt": "Shirt", "tshirt": "T-shirt", "pants": "Pants"}


def _fmt(value, kind: str, missing: str) -> str:
    if value is None:
        return missing
    if kind == "percent":
        return f"{float(value):.1f}"
    return f"{float(value):.3f}"


def _cell(ours, theirs, kind: str) -> str:
    return f"{_fmt(ours, kind, '-')} / {_fmt(theirs, kind, 'n/a')}"


def _count(n) -> str:
    return "-" if n is None else str(int(n))


def _get(d: Optional[dict], *keys):
    for key in keys:
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def table_rows(result: dict, paper: Optional[dict] = None) -> list:
    """The three tables as ``(title, header, rows)`` of strings.

    Parameters
    ----------
    result : dict
        The evaluate JSON (``table1``, ``table2``, ``table3``, ``counts``).
    paper : dict, optional
        The paper's values in the same layout; default ``result["paper"]``
        or :func:`paper.paper_values`.

    Returns
    -------
    list of (str, list of str, list of list of str)
    """
    if not isinstance(result, dict):
        raise TypeError(f"result must be a dict, got {type(result).__name__}")
    for key in ("table1", "table2", "table3"):
        if key not in result:
            raise ValueError(f"result must hold {key!r}")
    if paper is None:
        paper = result.get("paper") or paper_values()
    counts = result.get("counts", {})

    t1_header = ["true \\ recognised"] + [f"{c} (%)" for c in metrics.TABLE1_COLUMNS] + ["samples"]
    t1_rows = []
    rows = list(metrics.TABLE1_ROWS)
    if _get(counts, "table1", metrics.TABLE1_NONE_ROW):
        rows.append(metrics.TABLE1_NONE_ROW)  # the paper has no such row: n/a there
    for row in rows:
        cells = [_KEYPART_NAMES[row]]
        for col in metrics.TABLE1_COLUMNS:
            cells.append(
                _cell(_get(result, "table1", row, col), _get(paper, "table1", row, col), "percent")
            )
        cells.append(_count(_get(counts, "table1", row)))
        t1_rows.append(cells)

    t2_header = ["garment", "mean IoU, all points", "mean IoU, best point", "samples", "points"]
    t2_rows = []
    for g in metrics.GARMENTS:
        t2_rows.append(
            [
                _GARMENT_NAMES[g],
                _cell(
                    _get(result, "table2", g, "mean_all"),
                    _get(paper, "table2", g, "mean_all"),
                    "iou",
                ),
                _cell(
                    _get(result, "table2", g, "mean_best"),
                    _get(paper, "table2", g, "mean_best"),
                    "iou",
                ),
                _count(_get(counts, "table2", g, "samples")),
                _count(_get(counts, "table2", g, "points")),
            ]
        )

    t3_header = [
        "garment",
        "IoU > 0.5, at least 1 point (%)",
        "IoU > 0.5, both points (%)",
        "samples",
        "samples with 2 visible points",
    ]
    t3_rows = []
    for g in metrics.GARMENTS:
        n_one = _get(counts, "table3", g, "one")
        n_both = _get(counts, "table3", g, "both")
        t3_rows.append(
            [
                _GARMENT_NAMES[g],
                _cell(
                    _get(result, "table3", g, "one"), _get(paper, "table3", g, "one"), "percent"
                ),
                _cell(
                    _get(result, "table3", g, "both"), _get(paper, "table3", g, "both"), "percent"
                ),
                _count(n_one),
                _count(n_both),
            ]
        )

    threshold = _get(result, "parameters", "iou_threshold")
    size = _get(result, "parameters", "box_size") or metrics.BOX_SIZE
    if threshold is not None and float(threshold) != 0.5:
        t3_header[1] = f"IoU > {threshold:g}, at least 1 point (%)"
        t3_header[2] = f"IoU > {threshold:g}, both points (%)"
    out = [
        (
            "Table 1. Key-part recognition, percent of each true key part (ours / paper)",
            t1_header,
            t1_rows,
        ),
        (
            f"Table 2. Grasp points, mean IoU of {size} x {size} px boxes (ours / paper)",
            t2_header,
            t2_rows,
        ),
        ("Table 3. Grasp points, recall (ours / paper)", t3_header, t3_rows),
    ]
    return out + _extra_tables(result)


def _extra_tables(result: dict) -> list:
    """Rejection and segmentation tables, when the result has samples for them (not in the paper)."""
    out = []
    rej = result.get("rejection") or {}
    if _get(rej, "all", "samples"):
        rows = []
        for key, name in (
            ("textiles", "textiles (class none)"),
            ("hidden", "garments, key part hidden"),
            ("all", "all"),
        ):
            r = rej.get(key) or {}
            det = ", ".join(f"{k} {v}" for k, v in (r.get("detected_as") or {}).items())
            rows.append(
                [
                    name,
                    _fmt(r.get("percent"), "percent", "-"),
                    f"{r.get('rejected', 0)} / {r.get('samples', 0)}",
                    det or "-",
                ]
            )
        out.append(
            (
                "Rejection. Samples with no key part to see that got no detection (not in the paper)",
                ["samples", "rejected (%)", "rejected / samples", "detected as"],
                rows,
            )
        )
    loc = (result.get("localisation") or {}).get("rows") or {}
    if _get(loc, "all", "samples"):
        cm = 100 * float((result.get("localisation") or {}).get("distance_m", 0.05))
        rows = []
        for key, name in (
            ("NS", "NS (neck shirt)"),
            ("NTS", "NTS (neck t-shirt)"),
            ("W", "W (waist)"),
            ("all", "all"),
        ):
            r = loc.get(key) or {}
            rows.append(
                [
                    name,
                    _fmt(r.get("percent"), "percent", "-"),
                    f"{r.get('located', 0)} / {r.get('samples', 0)}",
                    f"{r.get('located_any_label', 0)} / {r.get('samples', 0)}",
                ]
            )
        out.append(
            (
                f"Localisation. Visible key parts recognised within {cm:g} cm of the label "
                "(not in the paper)",
                ["key part", "found (%)", "found / visible", "any key-part label within"],
                rows,
            )
        )
    seg = result.get("segmentation") or {}
    if seg.get("samples"):
        out.append(
            (
                "Segmentation. IoU of the detector's garment mask with NAME_mask.png (not in the paper)",
                ["samples", "median", "mean", "min", "lowest"],
                [
                    [
                        str(seg["samples"]),
                        _fmt(seg.get("median"), "iou", "-"),
                        _fmt(seg.get("mean"), "iou", "-"),
                        _fmt(seg.get("min"), "iou", "-"),
                        str(seg.get("min_name")),
                    ]
                ],
            )
        )
    return out


def _notes(result: dict, paper: Optional[dict]) -> list:
    if paper is None:
        paper = result.get("paper") or paper_values()
    notes = []
    counts = result.get("counts", {})
    if "samples" in counts:
        notes.append(
            f"{counts['samples']} test samples; Tables 2-3 use those whose key part was recognised correctly "
            "and that have at least one visible ground-truth grasp point."
        )
    if counts.get("keypart_hidden") or counts.get("textiles"):
        notes.append(
            f"Table 1's none row: {counts.get('textiles', 0)} textiles (class none) and "
            f"{counts.get('keypart_hidden', 0)} garments with a hidden key part; the right "
            "answer there is no detection (ND). Tables 2-3 leave them out."
        )
    if counts.get("errors"):
        notes.append(f"{counts['errors']} samples failed in detection and count as no detection.")
    if paper.get("note"):
        cells = [
            v
            for t in ("table1", "table2", "table3")
            for r in paper.get(t, {}).values()
            for v in r.values()
        ]
        missing = any(v is None for v in cells)
        notes.append(f"{'n/a: ' if missing else 'Paper: '}{paper['note']}.")
    if paper.get("citation"):
        notes.append(f"Paper: {paper['citation']}.")
    return notes


def render_markdown(result: dict, paper: Optional[dict] = None) -> str:
    """Tables 1-3 as GitHub Markdown, ``ours / paper`` in each cell.

    Parameters
    ----------
    result : dict
        The evaluate JSON.
    paper : dict, optional
        The paper's values (default ``result["paper"]``).

    Returns
    -------
    str
    """
    out = []
    for title, header, rows in table_rows(result, paper):
        out.append(f"**{title}**")
        out.append("")
        out.append("| " + " | ".join(header) + " |")
        out.append("|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
        for row in rows:
            out.append("| " + " | ".join(row) + " |")
        out.append("")
    for note in _notes(result, paper):
        out.append(f"- {note}")
    return "\n".join(out).rstrip() + "\n"


def render_text(result: dict, paper: Optional[dict] = None) -> str:
    """Tables 1-3 as aligned plain text for the terminal.

    Parameters
    ----------
    result : dict
        The evaluate JSON.
    paper : dict, optional
        The paper's values (default ``result["paper"]``).

    Returns
    -------
    str
    """
    out = []
    for title, header, rows in table_rows(result, paper):
        widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
        out.append(title)
        out.append(
            "  ".join(
                h.ljust(w) if i == 0 else h.rjust(w)
                for i, (h, w) in enumerate(zip(header, widths))
            )
        )
        for row in rows:
            out.append(
                "  ".join(
                    c.ljust(w) if i == 0 else c.rjust(w)
                    for i, (c, w) in enumerate(zip(row, widths))
                )
            )
        out.append("")
    out.extend(_notes(result, paper))
    return "\n".join(out).rstrip() + "\n"
