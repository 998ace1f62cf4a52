"""The PCL-equal VFH of the paper's key-part descriptor: the contract name
``clothgrasp_ros.perception.vfh``.

The module lives in :mod:`clothgrasp_ros.perception.keypart.paper.vfh` (``perception/`` is laid
out by stage, ``docs/design.md``); this name stays importable for the code written against
the original contract (``shared/DESIGN.md``, ``docs/design.md`` "Core types").
"""

from .keypart.paper.vfh import VFH_SIZE, compute_vfh

__all__ = ["compute_vfh", "VFH_SIZE"]
