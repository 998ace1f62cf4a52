"""The key-part model a detector uses: the bundled file, and whether a model fits a config.

A model trained on other descriptors would fail on every frame, blaming the
frame; these checks refuse it when it is loaded instead.
"""

from __future__ import annotations

import math
import os
from importlib import resources

from ...config import GraspDetectorConfig
from .classifier import KeypartClassifier
from .descriptor import descriptor_size
from .vfh import VFH_SIZE

__all__ = ["bundled_model_path", "load_model", "check_model"]

#: The descriptor variants a model can be trained on (see :func:`.descriptor.descriptor_size`).
_DESCRIPTORS = ("vfh", "vfh+shape", "vfh+shape+context")


def bundled_model_path() -> str:
    """Path of the key-part model shipped with the package (``clothgrasp_ros/data/keypart_model.npz``)."""
    return str(resources.files("clothgrasp_ros") / "data" / "keypart_model.npz")


def load_model(path) -> KeypartClassifier:
    """Read a key-part model and refuse one whose descriptors no variant makes.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    KeypartClassifier

    Raises
    ------
    OSError
        The file cannot be opened.
    ValueError
        Naming the file: not a valid model (see :meth:`KeypartClassifier.load`), or its
        descriptor length is none of the VFH (308), VFH + shape or VFH + shape + context sizes.
    """
    model = KeypartClassifier.load(path)
    sizes = tuple(descriptor_size(d) for d in _DESCRIPTORS)
    if model.n_features not in sizes:
        raise ValueError(
            f"{os.fspath(path)}: not a valid clothgrasp model: descriptors have "
            f"{model.n_features} values, expected the {VFH_SIZE} of a VFH, the {sizes[1]} "
            f"of a VFH with shape features or the {sizes[2]} of a VFH with shape and "
            f"context features"
        )
    return model


def check_model(model, config: GraspDetectorConfig) -> None:
    """Refuse a model trained with another descriptor than ``config``'s.

    Parameters
    ----------
    model : KeypartClassifier or an object with ``n_features`` and ``meta``
    config : GraspDetectorConfig

    Raises
    ------
    ValueError
        The model's descriptor length differs from ``config.descriptor``'s, or
        (``vfh+shape`` variants) it records another ``descriptor_vfh_weight``.
    """
    want = descriptor_size(config.descriptor)
    have = getattr(model, "n_features", None)
    meta_config = (getattr(model, "meta", {}) or {}).get("config", {})
    if have is not None and have != want:
        made = meta_config.get("descriptor", "?")
        raise ValueError(
            f"the key-part model has {have}-value descriptors (descriptor {made!r}) but "
            f"descriptor {config.descriptor!r} makes {want}: retrain the model or set "
            f"descriptor to match it"
        )
    # Same length, other scale: a vfh+shape(+context) model records the VFH weight it was
    # trained with (models without that record, e.g. hand-made ones, are taken as they are).
    made_w = meta_config.get("descriptor_vfh_weight")
    if (
        config.descriptor != "vfh"
        and isinstance(made_w, (int, float))
        and not math.isclose(float(made_w), config.descriptor_vfh_weight, rel_tol=1e-9)
    ):
        raise ValueError(
            f"the key-part model was trained with descriptor_vfh_weight {made_w!r} but the "
            f"config has {config.descriptor_vfh_weight!r}: retrain the model or set "
            f"descriptor_vfh_weight to match it"
        )
