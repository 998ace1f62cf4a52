"""Stage 11, grasp selection: the two grasp points from the key-part mask and the wrinkle candidates.

:func:`~.select.select_grasps` (what grasp_node runs) chooses between the
paper's Algorithms 2 and 3 (:mod:`.paper`) and the points placed from the key
part's geometry (:mod:`.improved`), then keeps them on the garment.
"""

from .select import GRASP_METHODS, select_grasps

__all__ = ["select_grasps", "GRASP_METHODS"]
