"""A command line's ``--ros-args`` parameters, checked before ``rclpy.init``.

:func:`check_ros_args` reads the ``--params-file`` files and ``-p`` overrides
of a command line before rclpy does, and refuses (with the file and the
parameter named) an unknown key in a clothgrasp node's section or in the
``/**`` section, and a value of the wrong type or out of range.  rclpy itself
silently ignores overrides of parameters a node never declares, so a typo
would otherwise pass unnoticed.  The syntax is that of
https://docs.ros.org/en/jazzy/How-To-Guides/Node-arguments.html.
"""

from __future__ import annotations

import os
from typing import Dict, List, Optional, Sequence

import yaml
from rclpy.parameter import Parameter

from ..io.params import read_params_file
from .common import NodeError, ParamSpec, check_value

__all__ = [
    "ALWAYS_ALLOWED",
    "parse_ros_args",
    "check_params_file",
    "check_ros_args",
    "command_line_overrides",
]

#: Parameters every rclpy node has (allowed in any section).
ALWAYS_ALLOWED = frozenset({"use_sim_time", "start_type_description_service"})

#: Prefix of ROS 2's standard QoS override parameters
#: (``qos_overrides.<topic>.subscription.<policy>``),
#: checked by rclpy and :class:`~.qos.MatchedSubscription`, not here.
QOS_OVERRIDES_PREFIX = "qos_overrides."

#: Options followed by a value, and what :func:`parse_ros_args` does with it.
_WITH_VALUE = {
    "--params-file": "file",
    "-p": "param",
    "--param": "param",
    "-r": "remap",
    "--remap": "remap",
}


def _always_allowed(key: str) -> bool:
    key = str(key)  # the nested YAML form is one key "qos_overrides" holding a mapping
    return (
        key in ALWAYS_ALLOWED
        or key == QOS_OVERRIDES_PREFIX[:-1]
        or key.startswith(QOS_OVERRIDES_PREFIX)
    )


def parse_ros_args(args: Sequence[str]) -> dict:
    """The parts of a command line's ``--ros-args`` sections the nodes check.

    Returns
    -------
    dict
        ``params_files`` (list of paths), ``params`` (list of
        ``(node or None, name, value string)`` from ``-p``), ``node_name``
        (from ``-r __node:=NAME``, or None).
    """
    out = {"params_files": [], "params": [], "node_name": None}
    args = list(args or [])
    in_ros = False
    i = 0
    while i < len(args):
        a = args[i]
        if a in ("--ros-args", "--"):
            in_ros = a == "--ros-args"
        elif in_ros and a in _WITH_VALUE and i + 1 < len(args):
            i += 1
            kind, item = _WITH_VALUE[a], args[i]
            if kind == "file":
                out["params_files"].append(item)
            elif ":=" in item:
                lhs, value = item.split(":=", 1)
                if kind == "param":
                    node, name = lhs.rsplit(":", 1) if ":" in lhs else (None, lhs)
                    out["params"].append((node, name, value))
                elif lhs.rsplit(":", 1)[-1] == "__node":
                    out["node_name"] = value
        i += 1
    return out


def _section_node(section: str) -> Optional[str]:
    """The node name a params-file section is for ('/**' -> '**', '/ns/x' -> 'x', 'x' -> 'x')."""
    s = section.strip("/")
    if s == "**":
        return "**"
    return s.rsplit("/", 1)[-1] if s else None


def _by_name(nodes: Dict[str, Sequence[ParamSpec]]) -> Dict[str, List[ParamSpec]]:
    """Parameter name -> the specs of that name among ``nodes``' (several nodes may declare one)."""
    every = {}
    for specs in nodes.values():
        for s in specs:
            every.setdefault(s.name, []).append(s)
    return every


def _refuse_bad_value(where: str, specs: Sequence[ParamSpec], value) -> None:
    """Raise ``NodeError("<where>: <reason>")`` when one of ``specs`` refuses ``value``."""
    for spec in specs:
        reason = check_value(
            spec, list(value) if isinstance(value, tuple) else value
        )  # YAML tuples as rclpy lists
        if reason:
            raise NodeError(f"{where}: {reason}")


def check_params_file(
    path,
    specs_by_node: Dict[str, Sequence[ParamSpec]],
    known_nodes: Dict[str, Sequence[ParamSpec]],
) -> None:
    """Refuse unknown or bad parameters of our nodes in one ``--params-file``.

    Parameters
    ----------
    path : str
    specs_by_node : dict name -> specs
        The nodes this process runs (their sections are checked strictly).
    known_nodes : dict name -> specs
        Every clothgrasp node; keys of the ``/**`` section must be one of
        theirs (or :data:`ALWAYS_ALLOWED`), and are checked against every
        spec of that name.  Sections of other nodes are left alone.

    Raises
    ------
    NodeError
        ``"<file>: <section>: unknown parameter 'x' ..."`` or
        ``"<file>: <section>: parameter 'x' = .. is out of range ..."``.
    """

    try:
        sections = read_params_file(path)
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    every = _by_name(known_nodes)
    for section, values in sections.items():
        node = _section_node(section)
        if node != "**" and node not in specs_by_node:
            continue  # another node's section
        table = every if node == "**" else _by_name({node: specs_by_node[node]})
        where = f"{path}: section {section!r}"
        for key, value in values.items():
            if _always_allowed(key):
                continue
            if key not in table:
                raise NodeError(
                    f"{where}: unknown parameter {key!r} "
                    + (
                        "(not a parameter of any clothgrasp node)"
                        if node == "**"
                        else f"of {node} (known: {', '.join(sorted(table))})"
                    )
                )
            _refuse_bad_value(where, table[key], value)


def check_ros_args(
    args: Sequence[str],
    specs_by_node: Dict[str, Sequence[ParamSpec]],
    known_nodes: Optional[Dict[str, Sequence[ParamSpec]]] = None,
) -> None:
    """Check a command line's params files and ``-p`` overrides before ``rclpy.init``.

    A missing params file, an unknown key in one of our sections or in
    ``/**``, or an out-of-range value raises :class:`NodeError` naming the
    file (or ``-p``) and the parameter.  ``-p name:=value`` must name a
    parameter of some clothgrasp node.
    """
    known_nodes = known_nodes or specs_by_node
    ros = parse_ros_args(args)
    if ros["node_name"] and len(specs_by_node) == 1:
        (only,) = specs_by_node.values()
        specs_by_node = {ros["node_name"]: only}
    for path in ros["params_files"]:
        if not os.path.isfile(path):
            raise NodeError(f"{path}: no such parameter file (--params-file)")
        check_params_file(path, specs_by_node, known_nodes)
    every = _by_name(known_nodes)
    for node, name, text in ros["params"]:
        if _always_allowed(name):
            continue
        if node is not None and node not in specs_by_node:
            continue  # meant for another node of the process
        table = every if node is None else _by_name({node: specs_by_node[node]})
        if name not in table:
            raise NodeError(
                f"-p {name}:={text}: unknown parameter {name!r}"
                + (f" of {node}" if node else " (not a parameter of any clothgrasp node)")
            )
        _refuse_bad_value(f"-p {name}:={text}", table[name], _yaml_value(text))


def _yaml_value(text: str):

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def command_line_overrides(args: Sequence[str], node_name: str) -> list:
    """The ``-p name:=value`` (and ``-p node:name:=value``) items of a command line for one node.

    Passed to the node as ``parameter_overrides`` they beat every
    ``--params-file`` entry, as a user expects.  rcl alone merges ``-p``
    into the ``/**`` section, so a file whose ``/**`` section comes before
    the node's own section would win over the command line.  Values are
    parsed as YAML, like rcl does (``5`` an integer, ``5.0`` a double).
    """

    out = {}
    for node, name, text in parse_ros_args(args)["params"]:
        if node is None or node.strip("/").rsplit("/", 1)[-1] == node_name:
            value = _yaml_value(text)
            if isinstance(value, list) and not value:
                continue  # rclpy cannot type an empty list; leave it to rcl
            try:
                out[name] = Parameter(name, value=value)
            except (TypeError, ValueError):
                continue  # an unsupported value: rcl reports it
    return list(out.values())
