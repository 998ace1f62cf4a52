"""The files one cloud's path through ``GraspDetector.detect`` visits, in order.

    python tools/call_path.py FRAME.pcd [--depth 8]

Runs ``detect`` once to warm up (models loaded, numba compiled), then once
more, serially, with a profile hook that records every call into the
package's files up to ``--depth`` frames below ``detect`` (the stage
functions and their direct helpers), leaving out the infrastructure files
(thread pools and timers, the core types, the result types, labels, config).
Consecutive calls in one file count once.  Prints the path and how many
files it visits, in how many steps, and how many times it returns to a file
it had left: a measure of how much the data flow goes back and forth between
modules.
"""

import argparse
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros import read_pcd  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402

#: Files left out of the path: infrastructure every stage calls.
INFRASTRUCTURE = ("_threads.py", "types.py", "results.py", "labels.py", "config.py")


def call_path(pcd, depth=8):
    """The list of package files (relative paths) the detection of ``pcd`` calls, in order."""
    det = GraspDetector(parallel=False)
    cloud = read_pcd(pcd)
    det.detect(cloud)
    pkg = str(ROOT / "clothgrasp_ros") + os.sep
    seq, level = [], [0]

    def profile(frame, event, arg):
        if event == "return":
            level[0] -= 1
        elif event == "call":
            level[0] += 1
            f = frame.f_code.co_filename
            if f.startswith(pkg) and level[0] <= depth and not f.endswith(INFRASTRUCTURE):
                f = f[len(pkg) :]
                if not seq or seq[-1] != f:
                    seq.append(f)

    sys.setprofile(profile)
    try:
        det.detect(cloud)
    finally:
        sys.setprofile(None)
    return seq


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pcd", help="an organized PCD frame")
    ap.add_argument("--depth", type=int, default=8, help="call depth below detect (default 8)")
    args = ap.parse_args(argv)
    if args.depth < 1:
        print(f"--depth must be >= 1, got {args.depth}", file=sys.stderr)
        return 2
    seq = call_path(args.pcd, args.depth)
    print(" > ".join(seq))
    seen, returns = set(), 0
    for f in seq:
        returns += f in seen
        seen.add(f)
    print(f"{len(seen)} files, {len(seq)} steps, {returns} returns to a file left before")
    return 0


if __name__ == "__main__":
    sys.exit(main())
