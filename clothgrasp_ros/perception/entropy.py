"""The orientation entropy of the paper's key-part stages: the contract name
``clothgrasp_ros.perception.entropy``.

The module lives in :mod:`clothgrasp_ros.perception.keypart.paper.entropy` (``perception/`` is laid
out by stage, ``docs/design.md``); this name stays importable for the code written against
the original contract (``shared/DESIGN.md``, ``docs/design.md`` "Core types").
"""

from .keypart.paper.entropy import entropy_candidates, orientation_entropy

__all__ = ["orientation_entropy", "entropy_candidates"]
