"""``clothgrasp bench [FILES...] [--naive] [--json OUT] [--frames N]``: timings of the pipeline.

Prints, for :meth:`GraspDetector.detect` on the given PCD files (default: a
few synthetic frames generated in a temporary folder), the per-stage and total
medians and 95th percentiles after warm-up, frames per second, the start-up
cost (model load, first frame with its lazy imports, numba cache loads and
thread pools), the peak resident memory, and the resident memory over the
timed frames (growth after warm-up, per-frame slope).  ``--naive`` also times
the naive composition of the same stages with the plain library calls
(:mod:`clothgrasp_ros.benchmark.naive`) on the same frames, side by side, and
prints the speed-up.  Frames are timed one after the other in this process;
the machine's load average is recorded, since a shared machine changes the
figures (take the median of several runs).

``clothgrasp bench --graph [--rate HZ] [--duration S] [FILES...]``: the ROS 2
node graph as separate processes on loopback (see
:mod:`clothgrasp_ros.benchmark.graph`): end-to-end latency, frames processed
and dropped, per-node CPU.
"""

from __future__ import annotations

import glob
import os
import platform
import resource
import sys
import tempfile
import time

import numpy as np

from ..benchmark.naive import naive_stage_times
from ..benchmark.startup import measure_startup
from ..io.bag import is_bag
from ..io.pcd import read_pcd, write_pcd
from ..synth import generate_dataset
from ._common import (
    add_input_arguments,
    check_at_least,
    detector_from_args,
    input_frames,
    write_json,
)

HELP = "per-stage timings of the pipeline"

#: Synthetic frames made when no file is given.
DEFAULT_SYNTHETIC = 6


def register(p):
    add_input_arguments(
        p,
        "*",
        "frames to time, e.g. ../shared/realdata/*.pcd, or rosbag2 bags (every cloud of "
        "the bag) (default: synthetic frames made in a temporary folder)",
    )
    p.add_argument(
        "--frames",
        type=int,
        default=60,
        help="timed frames, cycling over the files (default 60; 500 to check memory growth)",
    )
    p.add_argument(
        "--warmup", type=int, default=3, help="untimed frames after the first one (default 3)"
    )
    p.add_argument(
        "--serial",
        action="store_true",
        help="run the key-part and wrinkle stages one after the other (GraspDetector parallel=False)",
    )
    p.add_argument(
        "--startup-runs",
        type=int,
        default=3,
        metavar="N",
        help="fresh processes timed from start to their first result on the first frame "
        "(default 3, the median reported; 0: none; the bundled or --model model, default "
        "parameters)",
    )
    p.add_argument(
        "--cold",
        action="store_true",
        help="do not call GraspDetector.warmup() first: the first frame pays the start-up",
    )
    p.add_argument(
        "--synthetic",
        type=int,
        default=DEFAULT_SYNTHETIC,
        metavar="N",
        help=f"synthetic frames to generate when no file is given (default {DEFAULT_SYNTHETIC})",
    )
    p.add_argument("--seed", type=int, default=7, help="seed of the synthetic frames (default 7)")
    p.add_argument(
        "--naive",
        action="store_true",
        help="also time the naive composition (plain library calls) and print the speed-up",
    )
    p.add_argument(
        "--naive-frames",
        type=int,
        default=2,
        metavar="N",
        help="frames for the naive path (default 2: it takes seconds per frame)",
    )
    p.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    g = p.add_argument_group("node graph (--graph)")
    g.add_argument(
        "--graph",
        action="store_true",
        help="replay frames through replay_node, keypart_node, wrinkle_node and grasp_node as separate "
        "processes (loopback, private ROS_DOMAIN_ID); FILES: one file, folder or glob "
        "(default: shared/realdata when present, else synthetic frames)",
    )
    g.add_argument("--rate", type=float, default=5.0, help="replay rate in Hz (default 5)")
    g.add_argument(
        "--duration",
        type=float,
        default=30.0,
        help="measured seconds after a warm-up (default 30)",
    )
    g.add_argument(
        "--warmup-s",
        type=float,
        default=5.0,
        help="seconds after the first PoseArray before measuring (default 5)",
    )
    g.add_argument("--logs", metavar="DIR", help="keep the nodes' logs in DIR")
    g.add_argument(
        "--max-rate",
        type=float,
        default=0.0,
        help="max_rate_hz of keypart_node and wrinkle_node (default 0: every frame they can take)",
    )
    g.add_argument(
        "--bringup",
        action="store_true",
        help="run the four nodes in one clothgrasp_bringup process instead of four",
    )
    g.add_argument(
        "--threads",
        type=int,
        default=1,
        help="OMP/NUMBA/OPENBLAS threads per node process (default 1; 0: the environment's)",
    )
    g.add_argument(
        "--dds-profile",
        default="auto",
        metavar="XML|auto|none|shm",
        help="Fast DDS profile of the nodes: auto (default: $FASTDDS_DEFAULT_PROFILES_FILE when set, "
        "else none), none (Fast DDS defaults), shm (config/fastdds_large_messages.xml on loopback: "
        "clouds in shared memory) or an XML file",
    )


def _stats(values):
    a = np.asarray(values, float)
    return {
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "mean": float(a.mean()),
        "max": float(a.max()),
    }


def _rss_mib():
    """Current resident set size (MiB), from /proc (Linux) or ru_maxrss elsewhere."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return _peak_rss_mib()


def _peak_rss_mib():
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 2**20 if sys.platform == "darwin" else r / 1024.0


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _load():
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _synthetic_files(tmp, count, seed):

    if count < 1:
        raise ValueError(f"--synthetic must be >= 1, got {count}")
    generate_dataset(tmp, count=count, seed=seed)
    return sorted(glob.glob(os.path.join(tmp, "*.pcd")))


def _print_table(report):
    print(f"{'stage':<14}{'median ms':>11}{'p95 ms':>9}")
    for k, s in sorted(report["stages_ms"].items(), key=lambda kv: -kv[1]["median"]):
        print(f"{k:<14}{s['median']:>11.2f}{s['p95']:>9.2f}")
    t = report["total_ms"]
    print(
        f"{'total':<14}{t['median']:>11.2f}{t['p95']:>9.2f}   (p95 / median {t['p95'] / t['median']:.2f})"
    )
    s = report["startup_ms"]
    m = report["memory_mib"]
    warm = "not called" if s["warmup_call"] is None else f"{s['warmup_call']:.0f} ms"
    print(
        f"{report['fps']:.1f} frames/s over {report['frames']} frames of {len(report['files'])} file(s); "
        f"start-up: model load {s['model_load']:.0f} ms, warmup() {warm}, first frame {s['first_frame']:.0f} ms"
    )
    if s.get("process_to_first_result") is not None:
        ph = s["process_phases"]
        print(
            f"fresh process to first result: {s['process_to_first_result']:.0f} ms (median of "
            f"{len(s['process_runs'])}; import {ph['import']:.0f}, detector {ph['detector']:.0f}, "
            f"read {ph['read']:.0f}, first detect {ph['first_detect']:.0f} ms)"
        )
    print(
        f"memory: peak RSS {m['peak_rss']:.0f} MiB (before the first frame {m['before_first_frame']:.0f}); "
        f"RSS after warm-up {m['after_warmup']:.1f}, at the end {m['end']:.1f} "
        f"(growth {m['growth']:+.1f} MiB; over the second half {m['growth_second_half']:+.1f} MiB, "
        f"slope {m['slope_kib_per_frame']:+.2f} KiB/frame)"
    )


def _naive(detector, clouds, n_frames, fast_runs):

    naive = []
    fast = []
    for i in range(n_frames):
        cloud = clouds[i % len(clouds)]
        prep = detector.prepare(cloud)
        if not prep.garment.any():
            continue
        naive.append(naive_stage_times(cloud, detector, prep))
        fast.append(fast_runs[i % len(clouds)])
    if not naive:
        return None
    stages = [k for k in naive[0] if k != "total"]
    # The naive pipeline is the fast one with these stages swapped for their
    # plain library calls, run one after the other: the stages they share are
    # counted at the fast path's per-stage time (inflated when the fast path
    # runs stages in parallel, which favours the naive side).
    shared = [sum(v for k, v in f.items() if k not in stages and k != "total") for f in fast]
    naive_pipeline = [n["total"] + s for n, s in zip(naive, shared)]
    fast_total = float(np.median([f["total"] for f in fast]))
    out = {
        "frames": len(naive),
        "stages_ms": {k: float(np.median([n[k] for n in naive])) for k in stages},
        "fast_stages_ms": {k: float(np.median([f.get(k, 0.0) for f in fast])) for k in stages},
        "shared_ms": float(np.median(shared)),
        "total_ms": float(np.median(naive_pipeline)),
        "fast_total_ms": fast_total,
    }
    out["speedup"] = out["total_ms"] / fast_total
    return out


def _run_graph(args) -> int:
    # ROS (the ros extra): only --graph needs rclpy; the stage timings do not.
    from ..benchmark.graph import format_report, run_graph_benchmark

    if args.rate <= 0 or args.rate > 100:
        raise ValueError(f"--rate must be in (0, 100] Hz, got {args.rate}")
    if args.duration <= 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    if len(args.files) > 1:
        raise ValueError("--graph takes one file, folder or glob (quote a glob)")
    if args.param:
        raise ValueError("--graph: give node parameters in a --config params file, not -p")
    frames = args.files[0] if args.files else None
    if frames is not None and not (os.path.exists(frames) or glob.glob(frames)):
        raise ValueError(f"{frames}: no such file, folder or matching glob")
    if frames is not None:
        frames = os.path.abspath(frames)  # the nodes run in their log folder
    params_file = args.config
    if params_file is None:
        default = os.path.join(os.path.dirname(__file__), "..", "..", "config", "clothgrasp.yaml")
        params_file = os.path.abspath(default) if os.path.isfile(default) else None
    if args.model is not None and not os.path.isfile(args.model):
        raise ValueError(f"{args.model}: model file not found")
    if not 0 <= args.max_rate <= 1000:
        raise ValueError(f"--max-rate must be in [0, 1000] Hz, got {args.max_rate}")
    check_at_least(args, threads=0)
    if args.dds_profile not in ("auto", "none", "shm") and not os.path.isfile(args.dds_profile):
        raise ValueError(f"{args.dds_profile}: no such Fast DDS profile (--dds-profile)")
    report = run_graph_benchmark(
        frames,
        rate_hz=args.rate,
        duration_s=args.duration,
        warmup_s=args.warmup_s,
        params_file=params_file,
        model_path=os.path.abspath(args.model) if args.model else None,
        log_dir=args.logs,
        progress=lambda s: print(s, file=sys.stderr, flush=True),
        dds_profile={"none": None}.get(args.dds_profile, args.dds_profile),
        threads=args.threads or None,
        max_rate_hz=args.max_rate,
        bringup=args.bringup,
    )
    print(format_report(report))
    if args.json:
        write_json(args.json, report)
    return 0


def run(args) -> int:

    if args.graph:
        try:
            return _run_graph(args)
        except RuntimeError as exc:
            raise ValueError(f"bench --graph: {exc}") from None
    check_at_least(args, frames=1, warmup=0, naive_frames=1, startup_runs=0)
    load_start = _load()
    t0 = time.perf_counter()
    detector = detector_from_args(args)  # loads the model
    model_ms = (time.perf_counter() - t0) * 1e3
    if args.serial and hasattr(detector, "parallel"):
        detector.parallel = False
    with tempfile.TemporaryDirectory() as tmp:
        paths = [os.fspath(f) for f in args.files] or _synthetic_files(
            tmp, args.synthetic, args.seed
        )
        files, clouds = [], []
        for f in paths:
            if is_bag(f):
                for cloud, _, frame in input_frames(f, topic=args.topic):
                    files.append(f"{f}#{frame.index}")
                    clouds.append(cloud)
                continue
            if not os.path.isfile(f):
                raise ValueError(f"{f}: no such file")
            files.append(f)
            clouds.append(read_pcd(f))
        if args.files == []:
            files = [f"synthetic:{os.path.basename(f)}" for f in files]
        if not clouds:
            raise ValueError(f"{', '.join(paths)}: no frame to time")
        startup = None
        if args.startup_runs > 0:
            first_pcd = os.path.join(tmp, "startup_frame.pcd")
            write_pcd(first_pcd, clouds[0], encoding="binary")
            startup = measure_startup(first_pcd, model=args.model, runs=args.startup_runs)
    rss_before = _rss_mib()
    warmup_ms = None
    if not args.cold and hasattr(detector, "warmup"):
        warmup_ms = float(detector.warmup())
    t0 = time.perf_counter()
    first = detector.detect(clouds[0])
    first_ms = (time.perf_counter() - t0) * 1e3
    for i in range(args.warmup):
        detector.detect(clouds[(i + 1) % len(clouds)])
    rss_warm = _rss_mib()
    per_stage = {}
    totals = []
    rss = []
    last = {}
    t_all = time.perf_counter()
    for i in range(args.frames):
        det = detector.detect(clouds[i % len(clouds)])
        for k, v in det.timings_ms.items():
            if k != "total":
                per_stage.setdefault(k, []).append(v)
        totals.append(det.timings_ms["total"])
        last[i % len(clouds)] = det.timings_ms
        rss.append(_rss_mib())
    wall = time.perf_counter() - t_all
    half = len(rss) // 2
    slope = (
        float(np.polyfit(np.arange(len(rss) - half), rss[half:], 1)[0]) * 1024
        if len(rss) - half >= 2
        else 0.0
    )
    report = {
        "machine": {
            "cpu": _cpu_model(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "load_average": {"start": load_start, "end": _load()},
        },
        "files": files,
        "frames": args.frames,
        "warmup": args.warmup,
        "parallel_stages": bool(getattr(detector, "parallel", False)),
        "startup_ms": {
            "process_to_first_result": None
            if startup is None
            else startup["process_to_first_result_ms"],
            "process_runs": None if startup is None else startup["runs_ms"],
            "process_phases": None if startup is None else startup["phases_ms"],
            "model_load": model_ms,
            "warmup_call": warmup_ms,
            "first_frame": first_ms,
            "first_frame_stages": {k: float(v) for k, v in first.timings_ms.items()},
        },
        "stages_ms": {k: _stats(v) for k, v in per_stage.items()},
        "total_ms": _stats(totals),
        "fps": args.frames / wall,
        "memory_mib": {
            "peak_rss": _peak_rss_mib(),
            "before_first_frame": rss_before,
            "after_warmup": rss_warm,
            "end": rss[-1],
            "growth": rss[-1] - rss_warm,
            "growth_second_half": rss[-1] - rss[half] if half < len(rss) else 0.0,
            "slope_kib_per_frame": slope,
            "samples_every_10_frames": [round(v, 2) for v in rss[::10]],
        },
    }
    _print_table(report)
    if args.naive:
        naive = _naive(detector, clouds, args.naive_frames, last)
        report["naive"] = naive
        if naive is None:
            print("naive composition: no frame with a garment")
        else:
            print(
                f"naive composition (plain library calls), median of {naive['frames']} frame(s), ms:"
            )
            for k, nk in naive["stages_ms"].items():
                fk = naive["fast_stages_ms"][k]
                print(f"  {k:<12}{nk:>11.1f}  fast {fk:8.2f}  x{nk / max(fk, 1e-6):.0f}")
            print(f"  {'shared':<12}{naive['shared_ms']:>11.1f}  (other stages, fast path's time)")
            print(
                f"  {'pipeline':<12}{naive['total_ms']:>11.1f}  fast {naive['fast_total_ms']:8.2f}"
                f"  x{naive['speedup']:.1f}"
            )
    if args.json:
        write_json(args.json, report)
    return 0
