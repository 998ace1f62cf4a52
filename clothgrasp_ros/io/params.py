"""ROS 2 parameter files (``--params-file`` YAML) for the offline command and start-up checks.

Read as plain dicts; ``clothgrasp_ros.commands._common.detector_config_from_file``
makes the detector's config of them.
"""

from __future__ import annotations

import os
from typing import Any, Dict, Iterable, Optional

import yaml

__all__ = ["read_params_file"]


def read_params_file(path, nodes: Optional[Iterable[str]] = None) -> Dict[str, Dict[str, Any]]:
    """Read a ROS 2 parameter YAML file.

    Parameters
    ----------
    path : str or os.PathLike
    nodes : iterable of str, optional
        Keep only these node names (plus the ``/**`` wildcard section).

    Returns
    -------
    dict
        ``{node_name: {parameter: value}}``; the wildcard section is ``"/**"``.

    Raises
    ------
    ValueError
        When the file is not YAML or not in the ``node: ros__parameters:`` layout.
    """
    path = os.fspath(path)
    try:
        with open(path, "r", encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read parameter file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a parameter file maps node names to 'ros__parameters'")
    out: Dict[str, Dict[str, Any]] = {}
    for node, section in data.items():
        node = str(node)
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ValueError(f"{path}: section {node!r} has no 'ros__parameters'")
        params = section["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ValueError(f"{path}: {node}.ros__parameters must be a mapping")
        key = node if node.startswith("/") else node.lstrip("/")
        if nodes is None or key in ("/**",) or key in set(nodes):
            out[key] = dict(params)
    return out
