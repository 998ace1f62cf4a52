"""The learned key-part detector, ``keypart_detector: net``: a small fully convolutional network.

Input channels of the frame (:mod:`.channels`), the net's ONNX file and its
metadata run through ``cv2.dnn`` (:mod:`.model`; no torch at run time), the
most confident key-part region (:mod:`.detector`); its training on CPU with
torch (:mod:`.training`, the ``learn`` extra: :mod:`.unet`, :mod:`.augment`,
:mod:`.cache`, :mod:`.ensemble`, :mod:`.distill`).  Importing this package registers the name.
"""

from ..detector import register
from .detector import NetDetector
from .training import TrainedNet, train_net

register("net", trainer=train_net)(NetDetector)

__all__ = ["NetDetector", "TrainedNet", "train_net"]
