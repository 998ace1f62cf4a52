"""The key-part detector seam: what a detector is, and the one loader that builds it by name.

A key-part detector turns the scene stages' :class:`~..results.Frame` (the
cloud, the table plane, the garment's raised mask and outline, its normals,
the filled depth) into a :class:`~..results.KeypartResult` (label, region,
contour, evidence), which grasp selection, the nodes, ``clothgrasp detect``,
``evaluate`` and ``annotate`` use unchanged.  The config's ``keypart_detector``
names it:

* a name registered with :func:`register`; the name ``N`` of a detector that
  ships with the package is its subpackage ``clothgrasp_ros.perception.keypart.N``,
  imported on first use, whose ``__init__`` registers ``N`` (``paper``: the
  paper's entropy, contour, VFH and k-NN chain);
* or ``"package.module:Class"``, a detector of one's own package, imported on
  first use (it need not call :func:`register`; its trainer, if any, is the
  class's ``train``).

So a second detector is a subpackage of its own with a class that follows
:class:`KeypartDetector`, registered by its ``__init__``: nothing else of the
package changes but the config's description of ``keypart_detector``.

:func:`load_detector` is the one loader: the pipeline, keypart_node,
``clothgrasp train`` / ``evaluate`` / ``annotate`` and the tools build their
detector with it, so a bad name or a bad model file is refused in the same
words everywhere.
"""

from __future__ import annotations

import importlib
import re
from typing import Callable, Dict, Optional, Protocol, runtime_checkable

from ..config import DETECTOR_NAME, GraspDetectorConfig
from ..results import Frame, KeypartResult

__all__ = [
    "KeypartDetector",
    "register",
    "registered",
    "detector_class",
    "detector_trainer",
    "load_detector",
    "check_detector_name",
    "PACKAGE",
]

#: Where the detectors that ship with the package live: ``PACKAGE + "." + name``.
PACKAGE = __name__.rpartition(".")[0]

_REGISTRY: Dict[str, type] = {}
_TRAINERS: Dict[str, Callable] = {}
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@runtime_checkable
class KeypartDetector(Protocol):
    """What a key-part detector provides.

    Attributes
    ----------
    name : str
        Its ``keypart_detector`` name.
    model : object
        What it loaded (the paper's: the k-NN classifier); None if it needs nothing.

    A detector class also has ``from_config(config, model=None)``, a
    classmethod that builds it with its model (``model``: a path or an object
    the detector accepts; None: ``config.model_path``, else the detector's
    bundled model) and raises ValueError naming the file for a model it
    refuses.

    A detector that learns has a trainer (:func:`register`'s ``trainer``),
    ``trainer(samples, config, *, loader, base=None, jobs=1, progress=False,
    **options)``, used by ``clothgrasp train`` and ``evaluate``: ``samples``
    are sample paths (or ``Sample`` objects) that ``loader`` reads, ``base``
    a model to start from (``"bundled"``: the detector's own); it returns an
    object with ``model`` (what :meth:`from_config` accepts), ``save(path)``
    and ``summary()`` (a few lines for the terminal), and raises TypeError
    for an option it does not know.
    """

    name: str
    model: object

    def detect(self, frame: Frame, pool=None) -> KeypartResult:
        """The key part of ``frame``, or no detection.

        Parameters
        ----------
        frame : Frame
            A frame with a non-empty ``garment`` (the pipeline answers "no
            detection" for the others without asking the detector).
        pool : concurrent.futures.Executor or None
            The stage pool, for work the detector can run beside the calling
            thread (its result must not depend on it); None: run everything here.

        Returns
        -------
        KeypartResult
            Of the frame's (H, W); label None for no detection.
        """
        ...


def register(name: str, *, trainer: Optional[Callable] = None) -> Callable[[type], type]:
    """Class decorator: make ``cls`` the detector ``keypart_detector: name`` builds.

    ``trainer``: the function that fits its model (see :class:`KeypartDetector`), or None.

    Raises
    ------
    ValueError
        ``name`` is not lower-case letters, digits and ``_`` starting with a
        letter, or another class has it already.
    """
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"detector name must be lower-case letters, digits and '_' starting with a letter, "
            f"got {name!r}"
        )

    def deco(cls: type) -> type:
        old = _REGISTRY.get(name)
        if old is not None and old is not cls:
            raise ValueError(
                f"key-part detector {name!r} is registered already ({old.__module__}.{old.__qualname__})"
            )
        if not callable(getattr(cls, "from_config", None)) or not callable(
            getattr(cls, "detect", None)
        ):
            raise TypeError(
                f"{cls.__qualname__} needs from_config() and detect() to be a detector"
            )
        cls.name = name
        _REGISTRY[name] = cls
        if trainer is not None:
            _TRAINERS[name] = trainer
        return cls

    return deco


def registered() -> Dict[str, type]:
    """The detectors registered so far, by name (a copy)."""
    return dict(_REGISTRY)


def check_detector_name(name) -> None:
    """Refuse a ``keypart_detector`` value that no detector could have, without importing it.

    Raises
    ------
    ValueError
        Naming the parameter: neither a detector name nor ``"package.module:Class"``.
    """
    if not isinstance(name, str) or not DETECTOR_NAME.match(name):
        raise ValueError(
            f"keypart_detector must be a detector name (e.g. 'paper') or "
            f"'package.module:Class', got {name!r}"
        )


def detector_class(name: str) -> type:
    """The class ``keypart_detector: name`` builds (importing its module on first use).

    Raises
    ------
    ValueError
        Naming the parameter and the value: no such detector (the registered
        names listed), or its module fails to import.
    """
    check_detector_name(name)
    if name in _REGISTRY:
        return _REGISTRY[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"keypart_detector {name!r}: cannot import it ({exc})") from None
        if not callable(getattr(cls, "from_config", None)):
            raise ValueError(f"keypart_detector {name!r}: not a detector class (no from_config)")
        if not isinstance(getattr(cls, "name", None), str):
            cls.name = name
        return cls
    module = f"{PACKAGE}.{name}"
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise  # the detector's own dependency is missing: say that, not "unknown"
    if name not in _REGISTRY:
        known = sorted(set(_REGISTRY) | {"paper"})
        raise ValueError(
            f"keypart_detector {name!r}: no such detector (known: {', '.join(known)}; "
            f"or 'package.module:Class')"
        )
    return _REGISTRY[name]


def detector_trainer(name: str) -> Callable:
    """The trainer of detector ``name`` (:func:`register`'s ``trainer``, or a ``module:Class``
    detector's ``train``).

    Raises
    ------
    ValueError
        The detector is unknown, or it has no trainer.
    """
    cls = detector_class(name)
    trainer = _TRAINERS.get(name) or getattr(cls, "train", None)
    if trainer is None:
        raise ValueError(f"keypart_detector {name!r} has no trainer: it cannot be trained")
    return trainer


def load_detector(config: Optional[GraspDetectorConfig] = None, model=None) -> KeypartDetector:
    """The detector ``config.keypart_detector`` names, built with its model.

    Parameters
    ----------
    config : GraspDetectorConfig, optional
        Defaults of ``config/clothgrasp.yaml``.
    model : str or os.PathLike or object, optional
        The detector's model: a file, or an object it accepts (the paper's: a
        :class:`~.paper.classifier.KeypartClassifier`); None: ``config.model_path``,
        else the detector's bundled model.

    Returns
    -------
    KeypartDetector

    Raises
    ------
    ValueError
        An unknown detector, or a model the detector refuses (the message names the file).
    OSError
        The model file cannot be read.
    """
    config = config if config is not None else GraspDetectorConfig()
    cls = detector_class(config.keypart_detector)
    return cls.from_config(config, model=model)
