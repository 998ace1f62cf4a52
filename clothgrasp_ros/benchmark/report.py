"""Figures of the node-graph benchmark and the soak test: /diagnostics counters, RSS growth, the report."""

from __future__ import annotations

from typing import List, Optional

import numpy as np

__all__ = ["diag_counters", "counter_resets", "rss_growth", "format_report"]

_COUNTERS = ("frames_in", "frames_out", "frames_dropped", "frames_skipped")


def diag_counters(diag: dict) -> dict:
    """The integer frame counters of one node's /diagnostics values (strings) -> {name: int}."""
    out = {}
    for k in _COUNTERS:
        try:
            out[k] = int(diag[k])
        except (KeyError, ValueError):
            pass
    return out


def counter_resets(samples: List[dict], node: str) -> int:
    """How often a node's /diagnostics ``frames_in`` went down between two samples (a restarted node).

    Parameters
    ----------
    samples : list of dict
        ``samples`` of a :func:`run_graph_benchmark` report.
    node : str
        Node name (``keypart_node``, ...).
    """
    values = [smp["diagnostics"].get(node, {}).get("frames_in") for smp in samples]
    values = [v for v in values if v is not None]
    return sum(1 for a, b in zip(values, values[1:]) if b < a)


def rss_growth(
    samples: List[dict], node: str, warm_window_s=None, final_window_s=None
) -> Optional[dict]:
    """RSS growth of one node over a run: median RSS of a window after warm-up vs the last window.

    Parameters
    ----------
    samples : list of dict
        ``samples`` of a :func:`run_graph_benchmark` report (``t_s`` seconds
        since the measured window began, ``rss_mib`` name -> MiB or None).
    node : str
        Process name as in ``rss_mib``.
    warm_window_s : (float, float), optional
        Reference window [start, end) in s; default ``(min(60, T/4), min(120, T/2))``
        with T the last sample's ``t_s`` (minute 1-2 of a ten-minute run).
    final_window_s : float, optional
        Length of the final window in s, ending at T; default ``min(60, T/4)``
        (the last minute).

    Returns
    -------
    dict or None
        ``first_mib`` (first sample), ``warm_mib``, ``final_mib`` (medians),
        ``last_mib`` (last sample), ``max_mib``, ``growth_percent``
        (100 * (final - warm) / warm), ``warm_window_s``, ``final_window_s``;
        None when a window has no sample of the node.
    """
    pts = [(smp["t_s"], smp["rss_mib"].get(node)) for smp in samples]
    pts = [(t, v) for t, v in pts if v is not None]
    if not pts:
        return None
    total = pts[-1][0]
    if warm_window_s is None:
        warm_window_s = (min(60.0, total / 4), min(120.0, total / 2))
    if final_window_s is None:
        final_window_s = min(60.0, total / 4)
    lo, hi = (float(v) for v in warm_window_s)
    warm = [v for t, v in pts if lo <= t < hi]
    final = [v for t, v in pts if t >= total - float(final_window_s)]
    if not warm or not final:
        return None
    w, f = float(np.median(warm)), float(np.median(final))
    return {
        "first_mib": pts[0][1],
        "warm_mib": w,
        "final_mib": f,
        "last_mib": pts[-1][1],
        "max_mib": max(v for _, v in pts),
        "growth_percent": 100.0 * (f - w) / w,
        "warm_window_s": [lo, hi],
        "final_window_s": [total - float(final_window_s), total],
    }


def format_report(r: dict) -> str:
    """Human-readable lines of a :func:`run_graph_benchmark` result."""
    cap = f", max_rate_hz {r['max_rate_hz']:g}" if r.get("max_rate_hz") else ""
    cap += (
        ", one clothgrasp_bringup process (CPU and RSS: the whole process)"
        if r.get("bringup")
        else ""
    )
    lines = [
        f"graph at {r['rate_hz']:g} Hz{cap} for {r['duration_s']:.0f} s on {r['cores']} cores, load average "
        f"{r['load_average'][0]:.1f} ({r['frames']}):",
        f"  frames sent {r['frames_sent']}, processed {r['frames_processed']}, dropped {r['frames_dropped']} "
        f"({r['throughput_hz']:.2f} frames/s out, {r['detections']} with two grasp points)",
    ]
    lat = r["latency_ms"]
    if lat:
        lines.append(
            f"  end-to-end latency (replay stamp -> PoseArray): median {lat['median']:.0f} ms, "
            f"p95 {lat['p95']:.0f} ms, max {lat['max']:.0f} ms"
        )
    lines.append(
        f"  {'node':<14}{'CPU %':>8}{'RSS MiB':>9}{'proc ms (mean)':>16}{'in':>6}{'out':>6}{'dropped':>9}"
    )
    for name, n in r["nodes"].items():
        d = n["diagnostics"]
        cpu = "-" if n["cpu_percent"] is None else f"{n['cpu_percent']:.0f}"
        rss = "-" if n["rss_mib"] is None else f"{n['rss_mib']:.0f}"
        lines.append(
            f"  {name:<14}{cpu:>8}{rss:>9}{d.get('processing_ms_mean', '-'):>16}"
            f"{d.get('frames_in', '-'):>6}{d.get('frames_out', '-'):>6}{d.get('frames_dropped', '-'):>9}"
        )
    return "\n".join(lines)
