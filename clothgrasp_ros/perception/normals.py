"""The organized cloud's normals of the scene stages: the contract name
``clothgrasp_ros.perception.normals``.

The module lives in :mod:`clothgrasp_ros.perception.scene.normals` (``perception/`` is laid
out by stage, ``docs/design.md``); this name stays importable for the code written against
the original contract (``shared/DESIGN.md``, ``docs/design.md`` "Core types").
"""

from .scene.normals import estimate_normals

__all__ = ["estimate_normals"]
