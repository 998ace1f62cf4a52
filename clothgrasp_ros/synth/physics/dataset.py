"""A physics dataset folder: resumable, atomic per sample, the same plan and seeds as procedural.

Sample ``i`` of a dataset shows what :func:`clothgrasp_ros.synth.plan.sample_plan`
gives (garment classes round-robin, textiles and hidden key parts spread
evenly) and is drawn from :func:`clothgrasp_ros.synth.generator.sample_seed`
``(seed, i)``, so the output does not depend on ``jobs`` or on interruptions.

A sample is written into a hidden temporary folder, then moved into place
with its JSON last: a sample whose JSON is there is complete, and a run
that finds one (with the same seed, settings and engine version) skips it. A run removes
the temporary folders an interrupted one left (one run per folder at a time).

Each sample is ``NAME.pcd``, ``NAME.json``, ``NAME_mask.png`` and the part-label
image ``NAME_parts.png`` (:mod:`.parts`).

:func:`physics_scene` is scene ``index`` of a dataset as a pure function of
its arguments and :func:`write_scene` puts it in a folder: what an engine
that spreads work over machines (Ray, Dask) maps, one call per index
(docs/synth_physics.md, "At scale"); :func:`generate_physics_dataset` is
the same on one machine's processes.
"""

from __future__ import annotations

import gc
import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor

import cv2
from tqdm import tqdm

from ...io.dataset import save_sample
from ..garments import GARMENT_CLASSES
from ..generator import check_dataset_args, sample_name, sample_seed
from ..plan import sample_plan
from .parts import parts_path
from .scene import PhysicsConfig, make_physics_scene
from .sim import require_mujoco

__all__ = ["generate_physics_dataset", "is_complete", "physics_scene", "write_scene"]


def is_complete(out, name: str, seed: int, config: PhysicsConfig) -> bool:
    """Whether sample ``name`` is already in ``out``, whole, from this seed and these settings."""
    base = os.path.join(os.fspath(out), name)
    if not all(os.path.isfile(base + ext) for ext in (".pcd", "_mask.png", "_parts.png", ".json")):
        return False
    try:
        with open(base + ".json", encoding="utf-8") as f:
            gen = json.load(f).get("generator", {})
    except (OSError, ValueError):
        return False
    return (
        gen.get("engine") == "physics"
        and gen.get("seed") == seed
        and gen.get("physics") == json.loads(json.dumps(config.as_dict()))
    )


def physics_scene(
    seed: int,
    index: int,
    classes=GARMENT_CLASSES,
    textiles: float = 0.0,
    hidden: float = 0.0,
    config: PhysicsConfig = None,
) -> dict:
    """Scene ``index`` of the dataset of ``seed``: a pure function of its arguments.

    What :func:`generate_physics_dataset` writes as sample ``index`` (the plan of
    :func:`~clothgrasp_ros.synth.plan.sample_plan`, whose first items do not depend
    on the count, and the seed :func:`~clothgrasp_ros.synth.generator.sample_seed`).

    Parameters
    ----------
    seed, index : int
        Dataset seed and sample index (>= 0).
    classes, textiles, hidden
        As :func:`generate_physics_dataset`.
    config : PhysicsConfig, optional

    Returns
    -------
    dict
        ``name`` (``synth_NNNNNN``), ``cloud``, ``meta``, ``mask``, ``parts``
        (:func:`~.scene.make_physics_scene`).
    """
    if int(seed) < 0 or int(index) < 0:
        raise ValueError(f"seed and index must be >= 0, got {seed!r}, {index!r}")
    cfg = config or PhysicsConfig()
    kind, how = sample_plan(int(index) + 1, classes, textiles, hidden)[int(index)]
    scene = make_physics_scene(kind, sample_seed(seed, index), cfg, hidden=how)
    scene["meta"]["generator"]["index"] = int(index)
    scene["meta"]["generator"]["dataset_seed"] = int(seed)
    scene["name"] = sample_name(index)
    return scene


def write_scene(out, scene: dict) -> str:
    """Write a :func:`physics_scene` into ``out``, atomically (its JSON last); returns its name."""

    out = os.fspath(out)
    name = scene["name"]
    tmp = os.path.join(out, f".partial-{name}-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    paths = save_sample(tmp, name, scene["cloud"], scene["meta"], scene["mask"])
    if not cv2.imwrite(parts_path(tmp, name), scene["parts"]):
        raise OSError(f"could not write {parts_path(tmp, name)}")
    os.replace(parts_path(tmp, name), parts_path(out, name))
    for key in ("pcd", "mask", "json"):  # the JSON last: it marks the sample complete
        os.replace(paths[key], os.path.join(out, os.path.basename(paths[key])))
    os.rmdir(tmp)
    return name


def _job(args):
    out, index, seed, classes, textiles, hidden, cfg = args

    cv2.setNumThreads(1)
    name = sample_name(index)
    if is_complete(out, name, sample_seed(seed, index), cfg):
        return name, False
    write_scene(out, physics_scene(seed, index, classes, textiles, hidden, cfg))
    return name, True


def generate_physics_dataset(
    out,
    count: int,
    seed: int,
    classes=GARMENT_CLASSES,
    config: PhysicsConfig = None,
    jobs: int = 1,
    progress: bool = False,
    textiles: float = 0.0,
    hidden: float = 0.0,
):
    """Write ``count`` simulated samples into ``out``, skipping those already complete.

    Parameters
    ----------
    out : str or os.PathLike
        Output folder (created).
    count : int
        Number of samples (>= 1).
    seed : int
        Dataset seed (>= 0): same seed and settings, same bytes, whatever ``jobs``.
    classes : sequence of str
        Garment classes, round-robin.
    config : PhysicsConfig, optional
    jobs : int
        Worker processes (>= 1), each simulating one scene at a time.
    progress : bool
        A tqdm bar on stderr.
    textiles, hidden : float
        Shares of textiles (class ``none``) and of garments with the key part
        hidden (:func:`clothgrasp_ros.synth.plan.sample_plan`).

    Returns
    -------
    names : list of str
        Sample names, in index order.
    made : int
        How many were simulated (the others were already there).
    """
    require_mujoco()
    classes = check_dataset_args(count, jobs, classes)
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed!r}")
    cfg = config or PhysicsConfig()
    if not isinstance(cfg, PhysicsConfig):
        raise TypeError(f"config must be a PhysicsConfig, got {type(cfg).__name__}")
    sample_plan(count, classes, textiles, hidden)  # checks the fractions
    out = os.fspath(out)
    os.makedirs(out, exist_ok=True)
    # What an interrupted run left half-written: never a sample (its JSON is not in place).
    for entry in os.listdir(out):
        if entry.startswith(".partial-") and os.path.isdir(os.path.join(out, entry)):
            shutil.rmtree(os.path.join(out, entry), ignore_errors=True)
    tasks = [(out, i, int(seed), tuple(classes), textiles, hidden, cfg) for i in range(int(count))]
    bar = None
    if progress:
        bar = tqdm(total=len(tasks), unit="scene", desc="synth physics")
    names, made = [], 0
    try:
        if jobs == 1:
            results = map(_job, tasks)
            for name, new in results:
                names.append(name)
                made += new
                if bar:
                    bar.update(1)
        else:
            # As the procedural engine: sentinel-ended workers, the parent's objects frozen.
            with ProcessPoolExecutor(int(jobs), initializer=gc.freeze) as pool:
                for name, new in pool.map(_job, tasks, chunksize=1):
                    names.append(name)
                    made += new
                    if bar:
                        bar.update(1)
    finally:
        if bar:
            bar.close()
    return names, made
