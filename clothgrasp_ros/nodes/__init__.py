"""Thin rclpy nodes: parameters, topics and msg_adapters around ``perception``.

Modules, lowest first (none imports a later one): :mod:`.names` (node,
executable and topic names; pure data), :mod:`.qos`, :mod:`.common`
(ParamSpec, ClothgraspNode), :mod:`.params` (every node's ParamSpec table),
:mod:`.ros_args` (command-line checks), :mod:`.lifecycle` (``main()`` of the
executables), :mod:`._base` (DetectorNode), the four nodes, :mod:`.bringup`.
"""
