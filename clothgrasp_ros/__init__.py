"""clothgrasp_ros: grasp points to unfold a garment seen by an overhead RGB-D camera.

``from clothgrasp_ros import OrganizedCloud, read_pcd, write_pcd`` (contract).
"""

from .io.pcd import read_pcd, write_pcd
from .types import CameraIntrinsics, OrganizedCloud

__version__ = "0.1.0"

__all__ = ["CameraIntrinsics", "OrganizedCloud", "read_pcd", "write_pcd", "__version__"]
