"""clothgrasp_bringup: the whole graph in one process, on one executor.

Runs keypart_node, wrinkle_node and grasp_node (and replay_node when a
``path`` is given, on the command line or in the params file's
``replay_node`` section), each under its own name, so a params file's
sections apply to each node by name and its ``/**`` section (the shared
detector parameters of ``config/clothgrasp.yaml``) to all of them::

    clothgrasp_bringup --ros-args --params-file config/clothgrasp.yaml -p path:=/data/frames
    clothgrasp_bringup --ros-args --params-file config/clothgrasp.yaml \\
        -r /camera/depth_registered/points:=/my_camera/depth/points

In this process keypart_node and wrinkle_node share one subscription to the
cloud (:func:`share_input`): each frame goes through keypart_node's stages and
then wrinkle_node's, prepared (segmentation, normals) once, so every frame
processed gets both halves that grasp_node pairs.

Unknown or out-of-range parameters in the file, and a missing or bad model,
stop it at start-up with one line naming the file and the parameter (exit 1).
"""

from __future__ import annotations

import sys
from typing import List, Optional

import rclpy
from sensor_msgs.msg import PointCloud2

import msg_adapters

from . import names as N
from .grasp_node import GraspNode
from .keypart_node import KeypartNode
from .lifecycle import run_nodes
from .params import NODE_PARAMS, detector_field_names
from .replay_node import ReplayNode
from .ros_args import command_line_overrides
from .wrinkle_node import WrinkleNode

__all__ = ["NODE_CLASSES", "PREPARE_STAGES", "replay_path", "share_input", "make_graph", "main"]

#: The nodes of the graph, in the order they are made (that of :data:`~.names.NODE_NAMES`).
NODE_CLASSES = (ReplayNode, KeypartNode, WrinkleNode, GraspNode)


def replay_path(context=None, parameter_overrides=None) -> str:
    """The ``path`` parameter replay_node would get ('' when none is given)."""
    node = rclpy.create_node(
        ReplayNode.NODE_NAME,
        context=context,
        parameter_overrides=parameter_overrides or [],
        start_parameter_services=False,
        enable_rosout=False,
    )
    try:
        return str(node.declare_parameter("path", "").value or "")
    finally:
        node.destroy_node()


#: GraspDetectorConfig stages whose parameters make :meth:`GraspDetector.prepare`'s result.
PREPARE_STAGES = ("segmentation", "normals")


def share_input(keypart: KeypartNode, wrinkle: WrinkleNode):
    """One cloud subscription for both nodes: keypart_node's stages, then wrinkle_node's, on the same frame.

    With a subscription each (depth 1), a node that finishes first takes the
    newest frame while the other is still busy, so at high rates the two
    often work on different frames and grasp_node pairs few of them.  Here
    every processed frame gets both halves, and when their segmentation and
    normals parameters agree the frame is prepared once (keypart_node's
    :class:`Prepared` goes to wrinkle_node).  Returns the subscription (held
    by keypart_node).
    """
    fields = detector_field_names(PREPARE_STAGES)

    def on_cloud(msg):
        ok = keypart.guarded("PointCloud2", keypart.process, msg)
        last = keypart.last_prep
        prep = None
        if (
            ok
            and last is not None
            and last[0] == msg_adapters.header_key(msg.header)
            and all(getattr(keypart.config, n) == getattr(wrinkle.config, n) for n in fields)
        ):
            prep = last[1]
        wrinkle.guarded("PointCloud2", lambda m: wrinkle.process(m, prep=prep), msg)

    return keypart.subscribe(PointCloud2, keypart.params["cloud_topic"], on_cloud)


def make_graph(
    context=None,
    with_replay: Optional[bool] = None,
    overrides: Optional[dict] = None,
    shared_input: bool = True,
    **kwargs,
) -> List:
    """Make the graph's nodes (not spun).

    Parameters
    ----------
    context : rclpy.Context, optional
    with_replay : bool, optional
        Include replay_node; default: when it has a ``path``.
    overrides : dict, optional
        Node name -> list of ``rclpy.parameter.Parameter`` for that node
        (``"*"``: for every node), on top of the command line's.
    shared_input : bool
        keypart_node and wrinkle_node share one cloud subscription
        (:func:`share_input`) when their ``cloud_topic`` is the same.
    **kwargs
        Passed to every node (e.g. ``diagnostics_period_s``).

    Returns
    -------
    list of nodes
        In :data:`NODE_CLASSES` order.  On an error the nodes made so far
        are destroyed and the :class:`NodeError` is raised.
    """
    overrides = overrides or {}

    def params_for(name):
        return list(overrides.get("*", [])) + list(overrides.get(name, []))

    if with_replay is None:
        with_replay = bool(replay_path(context, params_for(ReplayNode.NODE_NAME)))
    nodes = []
    try:
        for cls in NODE_CLASSES:
            if cls is ReplayNode and not with_replay:
                continue
            extra = (
                {"subscribe": False} if shared_input and cls in (KeypartNode, WrinkleNode) else {}
            )
            nodes.append(
                cls(
                    context=context,
                    parameter_overrides=params_for(cls.NODE_NAME),
                    **extra,
                    **kwargs,
                )
            )
        if shared_input:
            keypart = next(n for n in nodes if isinstance(n, KeypartNode))
            wrinkle = next(n for n in nodes if isinstance(n, WrinkleNode))
            if keypart.params["cloud_topic"] == wrinkle.params["cloud_topic"]:
                share_input(keypart, wrinkle)
            else:
                for n in (keypart, wrinkle):
                    n._sub = n.subscribe_cloud()
    except Exception:
        for n in nodes:
            n.destroy_node()
        raise
    return nodes


def main(args=None) -> None:
    """Entry point of the ``clothgrasp_bringup`` executable (exit 1 on a start-up error)."""

    def make(argv):
        nodes = make_graph(
            overrides={name: command_line_overrides(argv, name) for name in NODE_PARAMS}
        )
        nodes[0].get_logger().info(
            "clothgrasp graph up: " + ", ".join(n.get_name() for n in nodes)
        )
        return nodes

    sys.exit(run_nodes(make, N.BRINGUP, NODE_PARAMS, args))


if __name__ == "__main__":
    main()
