"""Launch the clothgrasp node graph (for ROS 2 Jazzy installed from apt).

    ros2 launch clothgrasp_ros clothgrasp.launch.py
    cloud_topic:=/head_camera/depth_registered/points
    ros2 launch clothgrasp_ros clothgrasp.launch.py replay_path:=/data/frames rate_hz:=5.0

Starts keypart_node, wrinkle_node and grasp_node as separate processes with
the package's ``config/clothgrasp.yaml`` (or ``params_file``), the camera's
cloud remapped to ``cloud_topic``, and replay_node when ``replay_path`` is
given.  No DDS profile is needed: the nodes subscribe with the reliability
of the camera's publisher.  ``fastdds_profile`` (default ``''``, Fast DDS's
defaults) exports an XML profile to the nodes, e.g. the package's
``config/fastdds_large_messages.xml``, with which a 4.9 MB cloud crosses
processes in shared memory (give the camera driver the same profile).  To run
everything in one process instead, use ``ros2 run clothgrasp_ros clothgrasp_bringup``.

The pip install has no ``launch``; there, start the executables directly or
use ``clothgrasp_bringup`` (see the README).
"""

from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import LaunchConfigurationNotEquals
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from clothgrasp_ros.nodes import names as N
from launch import LaunchDescription

PACKAGE = N.PACKAGE
# The topic every node subscribes to (or replay_node publishes) by default,
# the nodes' `cloud_topic`.
DEFAULT_CLOUD_TOPIC = N.CLOUD_TOPIC


def generate_launch_description():
    share = FindPackageShare(PACKAGE)
    params_file = LaunchConfiguration("params_file")
    cloud_topic = LaunchConfiguration("cloud_topic")
    replay_path = LaunchConfiguration("replay_path")
    profile = LaunchConfiguration("fastdds_profile")
    remap = [(DEFAULT_CLOUD_TOPIC, cloud_topic)]
    common = {
        "package": PACKAGE,
        "namespace": LaunchConfiguration("namespace"),
        "output": "screen",
    }

    arguments = [
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([share, "config", "clothgrasp.yaml"]),
            description="ROS 2 parameter file of the nodes",
        ),
        DeclareLaunchArgument(
            "cloud_topic",
            default_value=DEFAULT_CLOUD_TOPIC,
            description="organized PointCloud2 of the camera (optical frame)",
        ),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the nodes"),
        DeclareLaunchArgument(
            "debug",
            default_value="false",
            description="keypart_node publishes its entropy image and candidates overlay",
        ),
        DeclareLaunchArgument(
            "replay_path",
            default_value="",
            description="PCD file, folder, glob or rosbag2 bag for replay_node (empty: no replay_node)",
        ),
        DeclareLaunchArgument(
            "rate_hz", default_value="5.0", description="replay_node rate in Hz"
        ),
        DeclareLaunchArgument(
            "fastdds_profile",
            default_value="",
            description="Fast DDS XML profile of the nodes (empty, the default: Fast DDS defaults; a performance "
            "option: the package's config/fastdds_large_messages.xml puts clouds in shared memory)",
        ),
    ]
    environment = [
        SetEnvironmentVariable(
            name, profile, condition=LaunchConfigurationNotEquals("fastdds_profile", "")
        )
        for name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
    ]

    def node(name, *parameters, **kwargs):
        """One of the package's nodes, run by its executable of the same name, with the params file first."""
        return Node(
            executable=name, name=name, parameters=[params_file, *parameters], **common, **kwargs
        )

    nodes = [
        node(
            N.REPLAY_NODE,
            {
                "path": replay_path,
                "rate_hz": ParameterValue(LaunchConfiguration("rate_hz"), value_type=float),
            },
            remappings=remap,
            condition=LaunchConfigurationNotEquals("replay_path", ""),
        ),
        node(
            N.KEYPART_NODE,
            {"debug": ParameterValue(LaunchConfiguration("debug"), value_type=bool)},
            remappings=remap,
        ),
        node(N.WRINKLE_NODE, remappings=remap),
        node(N.GRASP_NODE),
    ]
    return LaunchDescription(arguments + environment + nodes)
