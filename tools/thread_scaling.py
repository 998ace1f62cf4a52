"""How much two threads speed up each stage of the pipeline (why two cores give ~1.2x, not 2x).

Each stage runs on the real frames twice: one call after the other in one
thread, then the same calls split over two threads at once.  The ratio of the
two wall times is the stage's speed-up from a second thread: 2.0 when the
stage releases the GIL all the time and the two cores are free, 1.0 when it
holds the GIL (or the memory bus) all the time.  BLAS is limited to one
thread, as in the pipeline.

Usage::

    python tools/thread_scaling.py [../shared/realdata] [--json OUT]
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import threading
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = os.path.dirname(os.path.abspath(__file__))
    p.add_argument(
        "frames", nargs="?", default=os.path.join(here, "..", "..", "shared", "realdata")
    )
    p.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    args = p.parse_args(argv)
    files = sorted(glob.glob(os.path.join(args.frames, "*.pcd")))
    if len(files) < 2:
        print(f"{args.frames}: fewer than 2 PCD files", file=sys.stderr)
        return 2

    from threadpoolctl import threadpool_limits

    from clothgrasp_ros import read_pcd
    from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector
    from clothgrasp_ros.perception.pipeline import GraspDetector
    from clothgrasp_ros.perception.scene import segmentation as S
    from clothgrasp_ros.perception.scene.prepare import outline_of

    threadpool_limits(1, user_api="blas")
    clouds = [read_pcd(f) for f in files]
    det = GraspDetector(parallel=False)
    det.warmup()
    c = det.config
    planes = [S.fit_table_plane(x, distance=c.table_distance, _inliers=False)[0] for x in clouds]
    preps = [det.prepare(x) for x in clouds]
    paper = PaperDetector(c)
    cands = [paper.candidates(p).rc for p in preps]
    stages = {
        "plane + raised mask": lambda i: S.segment_garment(
            clouds[i],
            plane=S.fit_table_plane(clouds[i], distance=c.table_distance, _inliers=False)[0],
            min_area=c.min_garment_area_px,
        ),
        "outline": lambda i: outline_of(c, clouds[i], planes[i]),
        "entropy + candidates": lambda i: paper.candidates(preps[i]),
        "contours + descriptors": lambda i: paper.describe(preps[i], cands[i]),
        "wrinkle stages": lambda i: det.analyse_wrinkles(preps[i]),
    }
    n = len(clouds) - len(clouds) % 2
    first, second = list(range(0, n, 2)), list(range(1, n, 2))
    out = {}
    print(f"{'stage':<24}{'ms per call':>12}{'2-thread speed-up':>20}")
    for name, f in stages.items():
        for i in range(n):
            f(i)  # warm
        t0 = time.perf_counter()
        for i in range(n):
            f(i)
        one = time.perf_counter() - t0
        threads = [
            threading.Thread(target=lambda idx=idx: [f(i) for i in idx]) for idx in (first, second)
        ]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        two = time.perf_counter() - t0
        out[name] = {"ms_per_call": one / n * 1e3, "speedup_two_threads": one / two}
        print(f"{name:<24}{one / n * 1e3:>12.2f}{one / two:>19.2f}x")
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.2f}; {os.cpu_count()} CPUs; {n} frames")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"stages": out, "frames": n, "load_average_end": load[0]}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
