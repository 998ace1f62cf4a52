"""Parameters of the clothgrasp nodes: specs made from the detector config, start-up checks.

* :func:`detector_specs` turns the fields of
  :class:`~clothgrasp_ros.perception.config.GraspDetectorConfig` into
  :class:`~clothgrasp_ros.nodes.common.ParamSpec` rows (same names, defaults,
  descriptions and ranges), so ``config/clothgrasp.yaml``, the nodes and the
  offline ``clothgrasp`` command share one source of truth.  Each node
  declares the fields of the stages it runs (:data:`NODE_STAGES`).
* :func:`check_ros_args` reads the ``--params-file`` files and ``-p``
  overrides of a command line before rclpy does, and refuses (with the file
  and the parameter named) an unknown key in a clothgrasp node's section or
  in the ``/**`` section, and a value of the wrong type or out of range.
  rclpy itself silently ignores overrides of parameters a node never
  declares, so a typo would otherwise pass unnoticed.
"""
from __future__ import annotations

import dataclasses
import os
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from ..perception.config import GraspDetectorConfig, config_from_dict
from .common import NodeError, ParamSpec, check_value

__all__ = ["NODE_STAGES", "detector_field_names", "detector_specs", "detector_config", "parse_ros_args",
           "check_ros_args", "check_params_file", "ALWAYS_ALLOWED", "known_node_specs",
           "command_line_overrides"]

#: Detector stages (the ``stage`` metadata of GraspDetectorConfig's fields) each node runs.
NODE_STAGES = {
    "keypart_node": ("segmentation", "normals", "entropy", "candidates", "contour", "descriptor", "classifier"),
    "wrinkle_node": ("segmentation", "normals", "vesselness", "wrinkles", "roughness"),
    "grasp_node": ("grasp",),
}

#: Parameters every rclpy node has (allowed in any section).
ALWAYS_ALLOWED = frozenset({"use_sim_time", "start_type_description_service"})

#: Prefix of ROS 2's standard QoS override parameters (``qos_overrides.<topic>.subscription.<policy>``),
#: checked by rclpy and :class:`~.qos.MatchedSubscription`, not here.
QOS_OVERRIDES_PREFIX = "qos_overrides."


def _always_allowed(key: str) -> bool:
    key = str(key)  # the nested YAML form is one key "qos_overrides" holding a mapping
    return key in ALWAYS_ALLOWED or key == QOS_OVERRIDES_PREFIX[:-1] or key.startswith(QOS_OVERRIDES_PREFIX)


def known_node_specs() -> Dict[str, Tuple[ParamSpec, ...]]:
    """name -> PARAMS of every clothgrasp node (what ``/**`` and ``-p`` keys may name)."""
    from .grasp_node import GraspNode
    from .keypart_node import KeypartNode
    from .replay_node import ReplayNode
    from .wrinkle_node import WrinkleNode

    return {cls.NODE_NAME: cls.PARAMS for cls in (ReplayNode, KeypartNode, WrinkleNode, GraspNode)}


def detector_field_names(stages: Optional[Iterable[str]] = None) -> List[str]:
    """Names of the GraspDetectorConfig fields of ``stages`` (all when None), in field order."""
    keep = None if stages is None else set(stages)
    return [f.name for f in dataclasses.fields(GraspDetectorConfig)
            if keep is None or f.metadata.get("stage") in keep]


def _array_check(low, high):
    def check(values):
        if len(values) == 0:
            return "must not be empty"
        for v in values:
            if v != v or (low is not None and v < low) or (high is not None and v > high):
                return f"every value must lie in [{low}, {high}], got {v!r}"
        return None

    return check


def detector_specs(stages: Optional[Iterable[str]] = None) -> Tuple[ParamSpec, ...]:
    """ParamSpecs of the detector fields of ``stages`` (all fields when None).

    Tuples (``frangi_sigmas``) become double arrays whose every element must
    lie in the field's range; ``choices`` and ranges of scalars are copied.
    """
    specs = []
    keep = None if stages is None else set(stages)
    for f in dataclasses.fields(GraspDetectorConfig):
        meta = f.metadata
        if keep is not None and meta.get("stage") not in keep:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        low, high = meta.get("low"), meta.get("high")
        desc = f"{meta.get('description', '')} [detector, stage {meta.get('stage')}]"
        if isinstance(default, tuple):
            specs.append(ParamSpec(f.name, [float(v) for v in default], desc + f"; each in [{low}, {high}]",
                                   check=_array_check(low, high)))
            continue
        rng = None
        if low is not None and high is not None and isinstance(default, (int, float)) \
                and not isinstance(default, bool):
            rng = (type(default)(low), type(default)(high))
        specs.append(ParamSpec(f.name, default, desc, range=rng,
                               choices=tuple(meta["choices"]) if meta.get("choices") else None))
    return tuple(specs)


def detector_config(values: Dict, base: Optional[GraspDetectorConfig] = None) -> GraspDetectorConfig:
    """A GraspDetectorConfig from ``base`` (default: the defaults) with the detector keys of ``values``."""
    names = set(detector_field_names())
    d = (base or GraspDetectorConfig()).to_dict()
    d.update({k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in values.items() if k in names})
    return config_from_dict(d, source="parameters")


# ------------------------------------------------------------------ command line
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
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a == "--params-file" and i + 1 < len(args):
            out["params_files"].append(args[i + 1])
            i += 1
        elif in_ros and a in ("-p", "--param") and i + 1 < len(args):
            item = args[i + 1]
            i += 1
            if ":=" in item:
                name, value = item.split(":=", 1)
                node = None
                if ":" in name:
                    node, name = name.rsplit(":", 1)
                out["params"].append((node, name, value))
        elif in_ros and a in ("-r", "--remap") and i + 1 < len(args):
            item = args[i + 1]
            i += 1
            if ":=" in item:
                lhs, rhs = item.split(":=", 1)
                if lhs.rsplit(":", 1)[-1] == "__node":
                    out["node_name"] = rhs
        i += 1
    return out


def _section_node(section: str) -> Optional[str]:
    """The node name a params-file section is for ('/**' -> '**', '/ns/x' -> 'x', 'x' -> 'x')."""
    s = section.strip("/")
    if s == "**":
        return "**"
    return s.rsplit("/", 1)[-1] if s else None


def check_params_file(path, specs_by_node: Dict[str, Sequence[ParamSpec]], known_nodes: Dict[str, Sequence[ParamSpec]]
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
    from ..io.params import read_params_file

    try:
        sections = read_params_file(path)
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    every = {}
    for name, specs in known_nodes.items():
        for s in specs:
            every.setdefault(s.name, []).append(s)
    for section, values in sections.items():
        node = _section_node(section)
        if node == "**":
            for key, value in values.items():
                if _always_allowed(key):
                    continue
                if key not in every:
                    raise NodeError(f"{path}: section {section!r}: unknown parameter {key!r} "
                                    "(not a parameter of any clothgrasp node)")
                for spec in every[key]:
                    reason = check_value(spec, _as_param_value(spec, value))
                    if reason:
                        raise NodeError(f"{path}: section {section!r}: {reason}")
        elif node in specs_by_node:
            table = {s.name: s for s in specs_by_node[node]}
            for key, value in values.items():
                if _always_allowed(key):
                    continue
                if key not in table:
                    raise NodeError(f"{path}: section {section!r}: unknown parameter {key!r} of {node} "
                                    f"(known: {', '.join(sorted(table))})")
                reason = check_value(table[key], _as_param_value(table[key], value))
                if reason:
                    raise NodeError(f"{path}: section {section!r}: {reason}")


def _as_param_value(spec: ParamSpec, value):
    """A YAML value as rclpy would hand it to the node (tuples as lists)."""
    return list(value) if isinstance(value, tuple) else value


def check_ros_args(args: Sequence[str], specs_by_node: Dict[str, Sequence[ParamSpec]],
                   known_nodes: Optional[Dict[str, Sequence[ParamSpec]]] = None) -> None:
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
    every = {}
    for specs in known_nodes.values():
        for s in specs:
            every.setdefault(s.name, []).append(s)
    for node, name, text in ros["params"]:
        if _always_allowed(name):
            continue
        if node is not None and node not in specs_by_node:
            continue  # meant for another node of the process
        table = every if node is None else {s.name: [s] for s in specs_by_node[node]}
        if name not in table:
            raise NodeError(f"-p {name}:={text}: unknown parameter {name!r}"
                            + (f" of {node}" if node else " (not a parameter of any clothgrasp node)"))
        value = _yaml_value(text)
        for spec in table[name]:
            reason = check_value(spec, _as_param_value(spec, value))
            if reason:
                raise NodeError(f"-p {name}:={text}: {reason}")


def _yaml_value(text: str):
    import yaml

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
    from rclpy.parameter import Parameter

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
