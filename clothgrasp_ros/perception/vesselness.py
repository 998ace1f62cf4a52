"""The multiscale Frangi vesselness of the wrinkle stages: the contract name
``clothgrasp_ros.perception.vesselness``.

The module lives in :mod:`clothgrasp_ros.perception.wrinkles.vesselness` (``perception/`` is laid
out by stage, ``docs/design.md``); this name stays importable for the code written against
the original contract (``shared/DESIGN.md``, ``docs/design.md`` "Core types").
"""

from .wrinkles.vesselness import frangi

__all__ = ["frangi"]
