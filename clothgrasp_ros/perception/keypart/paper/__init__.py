"""The paper's key-part detector, ``keypart_detector: paper`` (Martínez & Ruiz-del-Solar, Sec. 3.1).

Orientation entropy of the normals (:mod:`.entropy`), candidates at its
maxima and at the garment's openings (:mod:`..openings`), an active contour
around each (:mod:`.contour`), the region's voxel grid, normals and VFH
(:mod:`.voxel`, :mod:`.patch_normals`, :mod:`.vfh`) with shape and context
features (:mod:`.descriptor`), the k-NN vote (:mod:`.classifier`,
:mod:`._knn`) and the choice among candidates (:mod:`.vote`), in
:class:`.detector.PaperDetector`; its model file (:mod:`.model`) and its
training (:mod:`.training`).  Importing this package registers the name.
"""

from ..detector import register
from .detector import PaperDetector
from .training import TrainedModel, train_detector_model

register("paper", trainer=train_detector_model)(PaperDetector)

__all__ = ["PaperDetector", "TrainedModel", "train_detector_model"]
