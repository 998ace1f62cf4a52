"""Names of the node graph: its nodes, their executables and modules, and its topics.

Pure data, a leaf module: it imports nothing, so ``setup.py`` can load it by
file path before the package is installed (``runpy.run_path``), and the
nodes, ``clothgrasp_bringup``, the launch file, ``clothgrasp bench --graph``
and ``clothgrasp detect --bag`` all take the names from here.  Topics without
a leading ``/`` are relative: they resolve in the node's namespace
(http://design.ros2.org/articles/topic_and_service_names.html).
"""

PACKAGE = "clothgrasp_ros"

#: The graph's nodes.  Each name is also the node's executable and
#: its section in ``config/clothgrasp.yaml``.
REPLAY_NODE = "replay_node"
KEYPART_NODE = "keypart_node"
WRINKLE_NODE = "wrinkle_node"
GRASP_NODE = "grasp_node"
#: In the order ``clothgrasp_bringup`` makes them.
NODE_NAMES = (REPLAY_NODE, KEYPART_NODE, WRINKLE_NODE, GRASP_NODE)

#: The executable that runs every node in one process, on one executor.
BRINGUP = "clothgrasp_bringup"

#: Executable -> the module whose ``main()`` it runs (``python -m MODULE`` runs the same).
EXECUTABLES = {
    **{name: f"{PACKAGE}.nodes.{name}" for name in NODE_NAMES},
    BRINGUP: f"{PACKAGE}.nodes.bringup",
}


def console_scripts() -> list:
    """``setup.py``'s ``console_scripts`` entry points of the executables."""
    return [f"{exe} = {module}:main" for exe, module in EXECUTABLES.items()]


# ------------------------------------------------------- camera (defaults of the topic parameters)
#: Organized PointCloud2 of the camera (the ``cloud_topic`` of every node that reads or plays it).
CLOUD_TOPIC = "/camera/depth_registered/points"
RGB_TOPIC = "/camera/rgb/image_raw"
DEPTH_TOPIC = "/camera/depth_registered/image_raw"
CAMERA_INFO_TOPIC = "/camera/rgb/camera_info"

# ---------------------------------------------------------------- outputs of the nodes
#: keypart_node: label-coded mask (mono8) and the key part's contour (PolygonStamped).
MASK_TOPIC = "clothgrasp/keypart/mask"
CONTOUR_TOPIC = "clothgrasp/keypart/contour"
#: keypart_node: the garment's outline (mono8, 255 garment / 0 not); grasp_node keeps
#: the grasp points on it.
GARMENT_TOPIC = "clothgrasp/garment/mask"
#: keypart_node with ``debug:=true``: the orientation entropy (32FC1) and the candidates
#: overlay (rgb8).
ENTROPY_TOPIC = "clothgrasp/debug/entropy"
OVERLAY_TOPIC = "clothgrasp/debug/candidates"
#: wrinkle_node: candidates (PointCloud2), vesselness (32FC1), roughness index (Float32).
CANDIDATES_TOPIC = "clothgrasp/wrinkles/candidates"
VESSELNESS_TOPIC = "clothgrasp/wrinkles/vesselness"
ROUGHNESS_TOPIC = "clothgrasp/roughness"
#: grasp_node: the two grasp poses (PoseArray) and the RViz markers (MarkerArray).
POSES_TOPIC = "clothgrasp/grasp_points"
MARKERS_TOPIC = "clothgrasp/markers"
#: Every node's status (diagnostic_msgs/DiagnosticArray, REP 107).
DIAGNOSTICS_TOPIC = "/diagnostics"
