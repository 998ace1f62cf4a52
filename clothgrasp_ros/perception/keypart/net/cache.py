"""The training cache: each sample's channels and labels at the net's resolution.

Making a training example runs the scene stages (segmentation, normals) on
the full frame, most of the time of a training run's first epoch; the
result (:func:`.channels.frame_channels` as float16, the labels as uint8,
the sample's garment class as :func:`garment_code`, about 50 KB compressed at
160 x 120) is kept in one ``.npz`` file per sample, named by a hash of the
sample's files (path, size, modification time), the scene stages'
parameters, the channels and the resolution, so a changed label or
parameter makes a new entry and retraining skips the scene stage.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Optional, Tuple

import numpy as np
from tqdm import tqdm

from ...config import GraspDetectorConfig
from ...scene.prepare import prepare_cloud
from .channels import (
    CHANNELS,
    CLASSES,
    GARMENTS,
    RESOLUTION,
    fit_size,
    frame_channels,
    label_image,
)

__all__ = [
    "default_cache_dir",
    "scene_key",
    "make_example",
    "cached_example",
    "examples",
    "garment_code",
]

#: The config stages whose parameters change a frame's channels.
SCENE_STAGES = ("segmentation", "normals")


def default_cache_dir() -> str:
    """``$XDG_CACHE_HOME/clothgrasp/net`` (default ``~/.cache/clothgrasp/net``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "clothgrasp", "net")


def _file_id(path) -> list:
    if not path or not os.path.isfile(path):
        return [None]
    st = os.stat(path)
    # the real path: a folder of links to another dataset's samples (a subset of it)
    # shares that dataset's cache entries
    return [os.path.realpath(path), st.st_size, st.st_mtime_ns]


def scene_key(paths: dict, config: GraspDetectorConfig, resolution: Tuple[int, int]) -> str:
    """The cache key (hex SHA-1) of a sample's files (``{"pcd", "json", "mask"}``) and settings."""
    scene = {
        f.name: getattr(config, f.name)
        for f in dataclasses.fields(config)
        if f.metadata.get("stage") in SCENE_STAGES
    }
    ident = {
        "files": [_file_id(paths.get(k)) for k in ("pcd", "json", "mask")],
        "scene": scene,
        "channels": CHANNELS,
        "classes": CLASSES,
        "resolution": list(resolution),
        # 2: the colour channels of block means (channels.py); 3: frames of another aspect
        # ratio than the net's at a 4:3 frame's scale, not squeezed (channels.content_box);
        # 4: the sample's garment class beside its labels (garment_code); 5: an outline that
        # holds none of the raised mask gives way to it (scene.prepare)
        "version": 5,
    }
    return hashlib.sha1(json.dumps(ident, sort_keys=True, default=list).encode()).hexdigest()


def garment_code(meta: dict) -> int:
    """The index in :data:`.channels.GARMENTS` of a sample's ``class`` (its JSON's), -1 when
    it names none of them (the garment head's loss leaves such a sample out)."""
    garment = (meta or {}).get("class")
    return GARMENTS.index(garment) if garment in GARMENTS else -1


def make_example(config: GraspDetectorConfig, sample, resolution: Tuple[int, int]):
    """(C, h, w) float32 channels and (h, w) uint8 labels of one labelled sample.

    The scene stages of ``config`` prepare the frame as detection does
    (:func:`~clothgrasp_ros.perception.scene.prepare.prepare_cloud`, segmented,
    not with the dataset's mask); the labels' garment is the dataset's
    ``NAME_mask.png`` when there is one, else the frame's outline.
    """
    frame = prepare_cloud(config, sample.cloud)
    x = frame_channels(frame, resolution)
    garment = sample.mask if sample.mask is not None else frame.garment_outline
    y = label_image(sample.meta.get("keypart"), np.asarray(garment, bool), resolution)
    # a frame of another aspect ratio, at the scale detection sees it, cut (around the
    # garment) or padded to the training examples' size
    return fit_size(x, y, resolution)


def cached_example(
    config: GraspDetectorConfig,
    sample_or_path,
    loader,
    resolution: Tuple[int, int],
    cache_dir: Optional[str],
):
    """:func:`make_example`, read from ``cache_dir`` when there (written there when not).

    ``sample_or_path``: a ``Sample`` (not cached without ``paths``) or a PCD path read by
    ``loader`` (reading it is cheap beside the scene stages; its ``paths`` give the key).
    ``cache_dir`` None: no cache.  Returns ``(name, x, y, garment)``, ``garment`` the
    sample's :func:`garment_code`.
    """
    sample = (
        loader(sample_or_path)
        if isinstance(sample_or_path, (str, os.PathLike))
        else (sample_or_path)
    )
    paths = getattr(sample, "paths", None) or None
    key = scene_key(paths, config, resolution) if (paths and cache_dir) else None
    entry = os.path.join(cache_dir, key + ".npz") if key else None
    if entry and os.path.isfile(entry):
        with np.load(entry) as z:
            return str(z["name"]), z["x"].astype(np.float32), z["y"], int(z["garment"])
    x, y = make_example(config, sample, resolution)
    g = garment_code(sample.meta)
    x = x.astype(np.float16)  # what the cache keeps: a cached and a fresh example are the same
    if entry:
        os.makedirs(cache_dir, exist_ok=True)
        tmp = entry + f".{os.getpid()}.tmp.npz"
        np.savez_compressed(tmp, name=sample.name, x=x, y=y, garment=g)
        os.replace(tmp, entry)
    return sample.name, x.astype(np.float32), y, g


def _example(task):
    config, sample, loader, resolution, cache_dir = task
    return cached_example(config, sample, loader, resolution, cache_dir)


def examples(
    samples, config, loader, resolution=RESOLUTION, cache_dir=None, progress=False, jobs=1
):
    """``(names list, X (N, C, h, w) float32, Y (N, h, w) uint8, G (N,) int64)`` of the
    samples (cached); ``G`` their :func:`.cache.garment_code`.

    ``jobs`` > 1: the scene stages of samples given as paths run in that many processes
    (the same examples, in the same order).
    """
    names, xs, ys, gs = [], [], [], []
    tasks = [(config, s, loader, resolution, cache_dir) for s in samples]
    paths = all(isinstance(s, (str, os.PathLike)) for s in samples)
    parallel = int(jobs) > 1 and paths and len(tasks) > 1
    with ProcessPoolExecutor(int(jobs)) if parallel else contextlib.nullcontext() as pool:
        results = pool.map(_example, tasks, chunksize=4) if parallel else map(_example, tasks)
        for name, x, y, g in tqdm(results, total=len(tasks), desc="scenes", unit="sample",
                                  disable=not progress):  # fmt: skip
            names.append(name)
            xs.append(x)
            ys.append(y)
            gs.append(g)
    return names, np.stack(xs), np.stack(ys), np.asarray(gs, np.int64)
