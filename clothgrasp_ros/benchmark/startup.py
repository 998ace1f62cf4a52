"""Process start to first result: one fresh Python process, as a node or a script starts.

``python -m clothgrasp_ros.benchmark.startup FILE.pcd [MODEL.npz]`` imports the
pipeline, builds a :class:`~clothgrasp_ros.perception.pipeline.GraspDetector`
(the model loaded), reads the frame and detects on it once, with no warm-up
(the first frame pays numba's cache loads and the lazy imports), then prints
one JSON line of its phases in ms.  :func:`measure_startup` runs that child
and times it from the parent, from ``Popen`` to the line's arrival, so the
interpreter's own start is counted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Optional

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.pipeline import GraspDetector

__all__ = ["measure_startup"]


def measure_startup(path: str, model: Optional[str] = None, runs: int = 3) -> dict:
    """Time ``runs`` fresh processes from start to their first :meth:`detect` result.

    Parameters
    ----------
    path : str
        A PCD file (the first frame).
    model : str or None
        Key-part model file; None: the bundled one.
    runs : int
        Processes to start one after the other (>= 1).

    Returns
    -------
    dict
        ``process_to_first_result_ms`` (median over the runs), ``runs_ms`` (each run) and
        ``phases_ms`` (the child's import, detector, read and first-detect times of the
        median run).

    Raises
    ------
    ValueError
        ``runs`` < 1, or a child failed (its stderr is in the message).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    cmd = [sys.executable, "-m", "clothgrasp_ros.benchmark.startup", os.fspath(path)]
    if model:
        cmd.append(os.fspath(model))
    results = []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ)
        )
        line = proc.stdout.readline()
        wall = (time.perf_counter() - t0) * 1e3
        _, err = proc.communicate()
        if proc.returncode != 0 or not line.strip():
            raise ValueError(f"start-up child failed ({proc.returncode}): {err.strip()[-500:]}")
        results.append((wall, json.loads(line)))
    results.sort(key=lambda r: r[0])
    wall, phases = results[len(results) // 2]
    return {
        "process_to_first_result_ms": wall,
        "runs_ms": [r[0] for r in results],
        "phases_ms": phases,
    }


def _child(argv) -> int:
    t0 = time.perf_counter()

    t1 = time.perf_counter()
    detector = GraspDetector(model=argv[1] if len(argv) > 1 else None)
    detector.model  # noqa: B018 - loaded before the frame, as a node does
    t2 = time.perf_counter()
    cloud = read_pcd(argv[0])
    t3 = time.perf_counter()
    det = detector.detect(cloud)
    t4 = time.perf_counter()
    phases = {
        "import": (t1 - t0) * 1e3,
        "detector": (t2 - t1) * 1e3,
        "read": (t3 - t2) * 1e3,
        "first_detect": (t4 - t3) * 1e3,
        "label": det.label,
    }
    print(json.dumps(phases), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
