"""Figures of the evaluation: confusion matrix and the worst failures.

Both draw on a bare ``matplotlib.figure.Figure`` with the Agg canvas, so
nothing touches pyplot's global state or needs a display.

The worst-failure figure reproduces the panels of the paper's Figure 4 for
the samples with the lowest grasp-point IoU: RGB, depth with the key-part
contour, vesselness with its maxima, and the chosen versus ground-truth grasp
points with their 51 x 51 boxes. Its arrays come from a callable, so any
source (a re-run of the pipeline's ``Detection``, or only the cloud) works.
"""

from __future__ import annotations

import os
from typing import Callable, Optional, Sequence

import numpy as np

from . import metrics
from .paper import paper_values
from .protocol import worst_records

__all__ = ["confusion_figure", "detection_arrays", "detection_figure", "worst_failures_figure"]


def _figure(width: float, height: float):
    # matplotlib takes ~0.3 s to import: only figures need it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> str:
    path = os.fspath(path)
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    fig.savefig(path, format="png", bbox_inches="tight")
    return path


def confusion_figure(result: dict, path, paper: Optional[dict] = None) -> str:
    """Table 1 as a heat map (PNG).

    Parameters
    ----------
    result : dict
        The evaluate JSON (``table1`` percent, ``counts``).
    path : str or os.PathLike
        Output PNG file; parent folders are created.
    paper : dict, optional
        The paper's values (default ``result["paper"]``); shown in brackets
        under ours where known.

    Returns
    -------
    str
        The path written.
    """
    if not isinstance(result, dict) or "table1" not in result:
        raise ValueError("result must be an evaluate dict holding 'table1'")
    if paper is None:
        paper = result.get("paper") or paper_values()
    rows, cols = metrics.TABLE1_ROWS, metrics.TABLE1_COLUMNS
    if (result.get("counts", {}).get("table1") or {}).get(metrics.TABLE1_NONE_ROW):
        rows = metrics.TABLE1_TRUTH_ROWS  # textiles and hidden key parts: ND is right
    values = np.full((len(rows), len(cols)), np.nan)
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            v = result["table1"].get(r, {}).get(c)
            if v is not None:
                values[i, j] = float(v)
    fig = _figure(6.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(np.nan_to_num(values, nan=0.0), cmap="Blues", vmin=0.0, vmax=100.0)
    fig.colorbar(im, ax=ax, label="percent of true key part")
    counts = result.get("counts", {}).get("table1", {})
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            text = "-" if np.isnan(values[i, j]) else f"{values[i, j]:.1f}"
            theirs = (paper.get("table1") or {}).get(r, {}).get(c)
            if theirs is not None:
                text += f"\n({float(theirs):.1f})"
            colour = "white" if not np.isnan(values[i, j]) and values[i, j] > 60 else "black"
            ax.text(j, i, text, ha="center", va="center", color=colour, fontsize=9)
    ax.set_xticks(range(len(cols)), labels=list(cols))
    ax.set_yticks(range(len(rows)), labels=[f"{r} (n={counts.get(r, '?')})" for r in rows])
    ax.set_xlabel("recognised")
    ax.set_ylabel("true key part")
    ax.set_title("Key-part recognition (ours; paper in brackets)")
    return _save(fig, path)


def _draw_points(ax, uv, marker, colour, label, size=None):
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if uv.shape[0] == 0:
        return
    ax.scatter(uv[:, 0], uv[:, 1], marker=marker, s=60, c=colour, label=label, linewidths=1.5)
    if size is not None:
        # matplotlib takes ~0.3 s to import: only figures need it
        from matplotlib.patches import Rectangle

        half = size // 2
        for u, v in metrics.round_uv(uv):
            ax.add_patch(
                Rectangle(
                    (u - half - 0.5, v - half - 0.5),
                    size,
                    size,
                    fill=False,
                    edgecolor=colour,
                    linewidth=1.0,
                )
            )


def _draw_polygon(ax, uv, colour, label):
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if uv.shape[0] < 2:
        return
    closed = np.vstack([uv, uv[:1]])
    ax.plot(closed[:, 0], closed[:, 1], "-", color=colour, linewidth=1.2, label=label)


def detection_arrays(cloud, detection) -> dict:
    """The panel arrays of one frame from a cloud and the pipeline's ``Detection``.

    Parameters
    ----------
    cloud : OrganizedCloud
        ``rgb`` (H, W, 3) uint8 or None and ``depth`` (H, W) float32 metres.
    detection : Detection or dict or None
        The pipeline's ``Detection`` (``wrinkles.vesselness``, ``wrinkles.rc``,
        ``contour_uv``, ``grasp_uv``) or a detect-JSON dict; read duck-typed,
        missing parts are left out.

    Returns
    -------
    dict
        ``rgb``, ``depth``, and where available ``vesselness`` (H, W),
        ``candidates_uv`` (N, 2), ``contour_uv`` (M, 2), ``det_uv`` (K, 2).
    """
    out = {"rgb": getattr(cloud, "rgb", None), "depth": getattr(cloud, "depth", None)}
    if detection is None:
        return out
    if isinstance(detection, dict):
        out["contour_uv"] = detection.get("contour_uv") or []
        out["det_uv"] = [gp["uv"] for gp in detection.get("grasp_points") or []]
        return out
    wrinkles = getattr(detection, "wrinkles", None)
    if wrinkles is not None and getattr(wrinkles, "vesselness", None) is not None:
        out["vesselness"] = wrinkles.vesselness
        rc = np.asarray(getattr(wrinkles, "rc", np.zeros((0, 2))), dtype=np.float64).reshape(-1, 2)
        out["candidates_uv"] = rc[:, ::-1]
    if getattr(detection, "contour_uv", None) is not None:
        out["contour_uv"] = np.asarray(detection.contour_uv, dtype=np.float64).reshape(-1, 2)
    if getattr(detection, "grasp_uv", None) is not None:
        out["det_uv"] = np.asarray(detection.grasp_uv, dtype=np.float64).reshape(-1, 2)
    return out


def _draw_row(axes, arrays: dict, rec: dict, title: str, size: int) -> None:
    """The four Figure-4 panels of one frame on ``axes`` (4 Axes)."""
    depth = arrays.get("depth")
    rgb = arrays.get("rgb")
    vessel = arrays.get("vesselness")
    contour = arrays.get("contour_uv")
    if contour is None:
        contour = rec.get("contour_uv") or []
    det_uv = arrays.get("det_uv")
    if det_uv is None:
        det_uv = rec.get("det_uv") or []
    gray = None if depth is None else np.ma.masked_invalid(np.asarray(depth, dtype=np.float64))
    # 1. RGB
    if rgb is not None:
        axes[0].imshow(np.asarray(rgb))
    elif gray is not None:
        axes[0].imshow(gray, cmap="gray")
    axes[0].set_title(title, fontsize=9)
    # 2. depth + key-part contour (detected solid; ground truth dashed where known)
    if gray is not None:
        axes[1].imshow(gray, cmap="viridis")
    _draw_polygon(axes[1], contour, "red", "detected key part")
    gt_poly = np.asarray(rec.get("polygon_uv") or [], dtype=np.float64).reshape(-1, 2)
    if gt_poly.shape[0] >= 2:
        closed = np.vstack([gt_poly, gt_poly[:1]])
        axes[1].plot(
            closed[:, 0], closed[:, 1], "--", color="white", linewidth=1.0, label="true key part"
        )
    axes[1].set_title("depth, key-part contour", fontsize=9)
    # 3. vesselness + maxima
    if vessel is not None:
        axes[2].imshow(np.asarray(vessel, dtype=np.float64), cmap="magma")
        _draw_points(axes[2], arrays.get("candidates_uv", []), ".", "cyan", "maxima")
        axes[2].set_title("vesselness, maxima", fontsize=9)
    else:
        axes[2].text(
            0.5,
            0.5,
            "vesselness not available",
            ha="center",
            va="center",
            transform=axes[2].transAxes,
        )
        axes[2].set_title("vesselness", fontsize=9)
    # 4. chosen vs ground-truth grasp points with their boxes
    if rgb is not None:
        axes[3].imshow(np.asarray(rgb))
    elif gray is not None:
        axes[3].imshow(gray, cmap="gray")
    _draw_points(axes[3], rec.get("gt_uv", []), "o", "lime", "ground truth", size)
    _draw_points(axes[3], det_uv, "x", "red", "chosen", size)
    ious = rec.get("point_ious")
    axes[3].set_title(
        "grasp points" + (f" (IoU {', '.join(f'{x:.2f}' for x in ious)})" if ious else ""),
        fontsize=9,
    )
    if axes[3].get_legend_handles_labels()[0]:
        axes[3].legend(loc="lower right", fontsize=7)
    base = rgb if rgb is not None else depth if depth is not None else vessel
    shape = None if base is None else np.shape(base)[:2]
    for ax in axes:
        if shape is not None:  # markers and boxes must not widen the view past the image
            ax.set_xlim(-0.5, shape[1] - 0.5)
            ax.set_ylim(shape[0] - 0.5, -0.5)
        ax.set_xticks([])
        ax.set_yticks([])


def detection_figure(
    cloud,
    detection,
    path,
    title: Optional[str] = None,
    truth: Optional[dict] = None,
    size: int = metrics.BOX_SIZE,
) -> str:
    """The paper's Figure 4 panels for one frame (PNG).

    Parameters
    ----------
    cloud : OrganizedCloud
        The frame.
    detection : Detection or dict
        The pipeline's answer (see :func:`detection_arrays`).
    path : str or os.PathLike
        Output PNG file.
    title : str, optional
        Title of the first panel (default: the label).
    truth : dict, optional
        A record with ``gt_uv`` / ``polygon_uv`` / ``point_ious`` to draw the
        ground truth too (e.g. :func:`protocol.score_sample`'s).
    size : int, optional
        Box side drawn around the grasp points, pixels.

    Returns
    -------
    str
        The path written.
    """
    arrays = detection_arrays(cloud, detection)
    label = (
        detection.get("label")
        if isinstance(detection, dict)
        else getattr(detection, "label", None)
    )
    fig = _figure(16.0, 3.6)
    axes = [fig.add_subplot(1, 4, k + 1) for k in range(4)]
    head = f"{title}: " if title else ""
    _draw_row(axes, arrays, truth or {}, f"{head}{label or 'no detection'}", size)
    fig.tight_layout()
    return _save(fig, path)


def worst_failures_figure(
    records: Sequence[dict],
    arrays_fn: Callable[[dict], dict],
    path,
    n: int = 5,
    size: int = metrics.BOX_SIZE,
) -> Optional[str]:
    """Figure-4 panels of the ``n`` lowest-IoU samples (PNG), one row each.

    Parameters
    ----------
    records : sequence of dict
        Per-sample records of :func:`protocol.evaluate` (``name``, ``label``,
        ``pred_label``, ``gt_uv``, ``det_uv``, ``contour_uv``, ``mean_iou``,
        ...). The worst are picked with :func:`protocol.worst_records`.
    arrays_fn : callable
        ``arrays_fn(record) -> dict`` with ``depth`` ((H, W) float, metres,
        NaN where invalid) and optionally ``rgb`` ((H, W, 3) uint8),
        ``vesselness`` ((H, W) float), ``candidates_uv`` ((N, 2) wrinkle
        maxima), ``contour_uv`` / ``det_uv`` (override the record's), e.g.
        :func:`detection_arrays` of a re-run of the pipeline.
    path : str or os.PathLike
        Output PNG file.
    n : int, optional
        How many samples (rows).
    size : int, optional
        Box side drawn around the grasp points, pixels.

    Returns
    -------
    str or None
        The path written, ``None`` when no record has a grasp-point IoU.
    """
    worst = worst_records(records, n)
    if not worst:
        return None
    fig = _figure(16.0, 3.4 * len(worst))
    for i, rec in enumerate(worst):
        arrays = arrays_fn(rec) or {}
        axes = [fig.add_subplot(len(worst), 4, 4 * i + k + 1) for k in range(4)]
        title = (
            f"{rec.get('name', '?')}: {rec.get('label')} -> {rec.get('pred_label')}\n"
            f"mean IoU {rec.get('mean_iou', float('nan')):.2f}, best {rec.get('best_iou', float('nan')):.2f}"
        )
        _draw_row(axes, arrays, rec, title, size)
    fig.tight_layout()
    return _save(fig, path)
