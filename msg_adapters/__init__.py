"""ROS 2 messages <-> numpy arrays and clothgrasp_ros types.  No algorithm here.

Every function copies: inputs (messages, arrays, headers) are never changed
or referenced by the result (the same rule as ``tf2_sensor_msgs``).
"""

from ._util import copy_header, header_key, stamp_ns
from .builders import (
    arrow_marker,
    grasp_orientations,
    line_strip_marker,
    make_camera_info,
    make_marker_array,
    make_polygon_stamped,
    make_pose_array,
    sphere_marker,
    text_marker,
)
from .image import IMAGE_ENCODINGS, array_to_image, depth_image_to_metres, image_to_array
from .pointcloud2 import (
    field_names,
    from_pointcloud2,
    make_pointcloud2,
    read_fields,
    to_pointcloud2,
)

__all__ = [
    "from_pointcloud2",
    "to_pointcloud2",
    "make_pointcloud2",
    "read_fields",
    "field_names",
    "image_to_array",
    "array_to_image",
    "depth_image_to_metres",
    "IMAGE_ENCODINGS",
    "make_pose_array",
    "grasp_orientations",
    "make_polygon_stamped",
    "make_marker_array",
    "sphere_marker",
    "arrow_marker",
    "line_strip_marker",
    "text_marker",
    "make_camera_info",
    "copy_header",
    "header_key",
    "stamp_ns",
]
