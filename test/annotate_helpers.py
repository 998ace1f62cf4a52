"""Small synthetic frames and a live ``clothgrasp annotate`` server for the annotate tests."""

from __future__ import annotations

import contextlib
import threading

from clothgrasp_ros.annotate.frames import FrameStore
from clothgrasp_ros.annotate.server import make_server
from clothgrasp_ros.io.pcd import write_pcd
from clothgrasp_ros.synth import SynthConfig, make_sample
from clothgrasp_ros.types import CameraIntrinsics

#: 160 x 120 frames: quick to detect, to send and to train on.
SMALL_CAMERA = CameraIntrinsics(fx=131.25, fy=131.25, cx=79.5, cy=59.5, width=160, height=120)


def write_frames(folder, classes=("shirt", "tshirt", "pants"), seed=3, bad=True):
    """Write ``frame_<i>.pcd`` (unlabelled synthetic scenes) and, with ``bad``, a broken PCD.

    Returns
    -------
    list of (name, meta, mask)
        The generator's ground truth of each frame (not written).
    """
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, cls in enumerate(classes):
        cloud, meta, mask = make_sample(cls, seed + i, SynthConfig(camera=SMALL_CAMERA))
        name = f"frame_{i}"
        write_pcd(folder / f"{name}.pcd", cloud, "binary_compressed")
        out.append((name, meta, mask))
    if bad:
        (folder / "broken.pcd").write_bytes(b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y\nnonsense\n")
    (folder / "notes.txt").write_text("not a frame\n")
    return out


@contextlib.contextmanager
def running_server(folder, labels=None, host="127.0.0.1"):
    """A server on an ephemeral port in a thread; yields (base_url, server)."""
    store = FrameStore(folder, labels)
    server = make_server(store, host, 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        host, port = server.server_address[:2]
        yield f"http://{host}:{port}", server
    finally:
        server.shutdown()
        server.server_close()
        thread.join(10)
