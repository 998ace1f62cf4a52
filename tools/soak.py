#!/usr/bin/env python3
"""Soak test: the separate-process node graph replaying frames for a long, bounded time.

Usage: python tools/soak.py [--rate 15] [--duration 600] [--max-rate 3] [--json OUT] [FRAMES]

replay_node, keypart_node, wrinkle_node and grasp_node run as four processes
on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a private
``ROS_DOMAIN_ID``) through :func:`clothgrasp_ros.benchmark.graph.run_graph_benchmark`
(the ``clothgrasp bench --graph`` machinery), sampled every ``--sample-s``
seconds.  The run stops by itself after ``--warmup-s + --duration`` seconds
of frames, SIGINTs the nodes and reports:

* every node process alive at the end, no /diagnostics counter reset, exit
  status 0 after the SIGINT;
* RSS (VmRSS) of each node: median of minute 1-2 against the median of the
  last minute (shorter runs: the same windows scaled to the run), target
  growth < ``--max-growth`` percent;
* frames published (replay_node), received / processed / dropped / skipped
  per node (their /diagnostics), and end to end (the probe);
* end-to-end latency (replay stamp -> PoseArray) median / p95.

Exit status 0 when every check passes, 1 when one fails, 2 on a start-up error.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from clothgrasp_ros.benchmark.graph import (
    counter_resets,
    diag_counters,
    format_report,
    rss_growth,
    run_graph_benchmark,
)
from clothgrasp_ros.benchmark.processes import PACKAGE_ROOT  # noqa: E402


def summarize(report: dict, max_growth_percent: float = 5.0) -> dict:
    """The soak verdict of a sampled :func:`run_graph_benchmark` report.

    Parameters
    ----------
    report : dict
        With ``samples`` (``sample_period_s`` > 0).
    max_growth_percent : float
        RSS growth limit after warm-up (percent).

    Returns
    -------
    dict
        ``nodes`` (name -> ``alive``, ``exit_status``, ``counter_resets``,
        ``rss`` (see :func:`rss_growth`), ``frames`` (its /diagnostics
        counters)), ``checks`` (name -> bool), ``passed`` (bool).
    """
    samples = report.get("samples")
    if not samples:
        raise ValueError("report has no samples (run with sample_period_s > 0)")
    nodes = {}
    for name in report["nodes"]:
        proc = report["nodes"][name]["process"]
        diag = report["nodes"][name]["diagnostics"]
        nodes[name] = {
            "alive": report["alive_at_end"].get(proc),
            "exit_status": report["exit_status"].get(proc),
            "counter_resets": counter_resets(samples, name),
            "rss": rss_growth(samples, proc),
            "frames": diag_counters(diag),
        }
    growths = [n["rss"]["growth_percent"] for n in nodes.values() if n["rss"]]
    checks = {
        "all_alive": all(n["alive"] for n in nodes.values()) and report["failure"] is None,
        "clean_exit": all(n["exit_status"] == 0 for n in nodes.values()),
        "no_restart": all(n["counter_resets"] == 0 for n in nodes.values()),
        "rss_growth_ok": len(growths) == len(nodes)
        and all(g < max_growth_percent for g in growths),
        "frames_processed": report["frames_processed"] > 0,
    }
    return {
        "nodes": nodes,
        "checks": checks,
        "passed": all(checks.values()),
        "max_growth_percent": max_growth_percent,
    }


def format_summary(report: dict, summary: dict) -> str:
    """Human-readable lines: the benchmark's report, then the soak table and checks."""
    lines = [
        format_report(report),
        "",
        f"  {'node':<14}{'alive':>6}{'exit':>5}{'resets':>7}{'RSS first':>10}{'warm':>7}{'final':>7}"
        f"{'max':>7}{'growth %':>9}{'in':>7}{'out':>7}{'dropped':>8}{'skipped':>8}",
    ]
    for name, n in summary["nodes"].items():
        r, f = n["rss"] or {}, n["frames"]

        def mib(k):
            return f"{r[k]:.0f}" if k in r else "-"

        growth = f"{r['growth_percent']:+.2f}" if r else "-"
        lines.append(
            f"  {name:<14}{str(n['alive']):>6}{str(n['exit_status']):>5}{n['counter_resets']:>7}"
            f"{mib('first_mib'):>10}{mib('warm_mib'):>7}{mib('final_mib'):>7}{mib('max_mib'):>7}"
            f"{growth:>9}{f.get('frames_in', '-'):>7}{f.get('frames_out', '-'):>7}"
            f"{f.get('frames_dropped', '-'):>8}{f.get('frames_skipped', '-'):>8}"
        )
    any_r = next((n["rss"] for n in summary["nodes"].values() if n["rss"]), None)
    if any_r:
        lines.append(
            f"  RSS windows: warm {any_r['warm_window_s'][0]:.0f}-{any_r['warm_window_s'][1]:.0f} s, "
            f"final {any_r['final_window_s'][0]:.0f}-{any_r['final_window_s'][1]:.0f} s of the measured "
            f"window (medians; MiB)"
        )
    lines.append(
        "  checks: "
        + ", ".join(f"{k} {'ok' if v else 'FAILED'}" for k, v in summary["checks"].items())
    )
    lines.append("  soak " + ("PASSED" if summary["passed"] else "FAILED"))
    if report.get("failure"):
        lines.append(f"  failure: {report['failure']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "frames",
        nargs="?",
        help="replay_node path: file, folder or glob (default: "
        "shared/realdata when present, else synthetic frames)",
    )
    parser.add_argument("--rate", type=float, default=15.0, help="replay rate in Hz (default 15)")
    parser.add_argument(
        "--duration",
        type=float,
        default=600.0,
        help="measured seconds after warm-up (default 600)",
    )
    parser.add_argument(
        "--warmup-s",
        type=float,
        default=10.0,
        help="seconds after the first PoseArray (default 10)",
    )
    parser.add_argument(
        "--max-rate",
        type=float,
        default=3.0,
        help="max_rate_hz of keypart_node and wrinkle_node, so both take the same frames "
        "(default 3; 0: every frame they can)",
    )
    parser.add_argument(
        "--sample-s", type=float, default=5.0, help="sampling period in s (default 5)"
    )
    parser.add_argument(
        "--max-growth", type=float, default=5.0, help="RSS growth limit in percent (default 5)"
    )
    parser.add_argument(
        "--config",
        default=str(PACKAGE_ROOT / "config" / "clothgrasp.yaml"),
        help="--params-file of the nodes (default config/clothgrasp.yaml)",
    )
    parser.add_argument("--model", help="keypart_node model_path (default: the bundled model)")
    parser.add_argument("--logs", metavar="DIR", help="keep the nodes' logs in DIR")
    parser.add_argument(
        "--json", metavar="OUT", help="write the report, its samples and the verdict as JSON"
    )
    args = parser.parse_args(argv)
    for name in ("rate", "duration", "sample_s"):
        if not getattr(args, name) > 0:
            parser.error(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if args.frames and not os.path.exists(args.frames) and "*" not in args.frames:
        parser.error(f"{args.frames}: no such file or folder")
    t0 = time.time()
    try:
        report = run_graph_benchmark(
            args.frames,
            rate_hz=args.rate,
            duration_s=args.duration,
            warmup_s=args.warmup_s,
            params_file=args.config if os.path.isfile(args.config) else None,
            model_path=os.path.abspath(args.model) if args.model else None,
            log_dir=args.logs,
            max_rate_hz=args.max_rate,
            sample_period_s=args.sample_s,
            raise_on_exit=False,
            progress=lambda s: print(s, file=sys.stderr, flush=True),
        )
    except RuntimeError as exc:
        print(f"soak: error: {exc}", file=sys.stderr)
        return 2
    summary = summarize(report, args.max_growth)
    report["soak"] = summary
    report["wall_clock_s"] = time.time() - t0
    print(format_summary(report, summary))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=1)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0 if summary["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
