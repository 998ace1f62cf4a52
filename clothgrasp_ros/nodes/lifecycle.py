"""Start-up and spin of the executables: one node (:func:`run_node`) or several on one executor (:func:`run_nodes`).

The rclpy lifecycle of ros2/examples (``rclpy.init(args=args)``, spin an
executor, ``except (KeyboardInterrupt, ExternalShutdownException)``, then
``destroy_node()`` and ``rclpy.try_shutdown()``), with two additions, each
needed for a tested behaviour:

* the command line's parameters are checked before ``rclpy.init``
  (:func:`~.ros_args.check_ros_args`): an unknown parameter or a value out of
  range is one ``[ERROR]`` line naming the file and the parameter, exit 1,
  instead of rcl's multi-line error or a typo rclpy silently ignores;
* a no-op Python SIGINT handler: rclpy's own handler (installed by
  ``rclpy.init``) still shuts the context down and the executor stops, so
  Ctrl-C is a clean exit 0; Python's default handler raises
  ``KeyboardInterrupt`` wherever the main thread is, and inside rclpy's
  ``take_message`` it surfaces as a pybind11 ``RuntimeError`` (a traceback,
  exit 1).

Each executable also registers :mod:`faulthandler` on SIGUSR1: ``kill -USR1 PID``
prints every thread's Python stack to the node's stderr (a node that does not
stop on Ctrl-C shows where it waits; :meth:`GraphProcesses.stop
<clothgrasp_ros.benchmark.processes.GraphProcesses.stop>` asks for it before it
kills a child).
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
from typing import Callable, Dict, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from .common import NodeError, ParamSpec
from .params import known_node_specs
from .ros_args import check_ros_args, command_line_overrides

__all__ = ["init_rclpy", "run_nodes", "run_node"]


def _fatal(name: str, message: str) -> None:
    """One line on stderr, formatted like an rclpy log line (used before rclpy.init)."""
    print(f"[ERROR] [{name}]: {message}", file=sys.stderr, flush=True)


def init_rclpy(
    args, name: str, specs_by_node: Optional[Dict[str, Sequence[ParamSpec]]] = None
) -> bool:
    """Check the command line's parameters against ``specs_by_node``, then ``rclpy.init(args=args)``.

    Returns False (after printing one line naming the file / parameter)
    when the parameters are refused or rclpy cannot parse the arguments.
    """
    try:
        if specs_by_node:
            check_ros_args(args, specs_by_node, known_node_specs())
    except NodeError as exc:
        _fatal(name, str(exc))
        return False
    if threading.current_thread() is threading.main_thread():
        signal.signal(
            signal.SIGINT, lambda signum, frame: None
        )  # rclpy's handler alone stops the executor
        if hasattr(signal, "SIGUSR1"):
            faulthandler.register(signal.SIGUSR1, all_threads=True)
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rclpy's RCLError: unparsable --ros-args, a params file rcl refuses
        _fatal(
            name, f"cannot start: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
        )
        return False
    return True


def run_nodes(
    make_nodes: Callable[[list], list],
    name: str,
    specs_by_node: Dict[str, Sequence[ParamSpec]],
    args=None,
) -> int:
    """Check the parameters, init rclpy, spin ``make_nodes(args)`` on one executor until shut down, clean up.

    Parameters
    ----------
    make_nodes : callable(args) -> list of nodes
        Called after ``rclpy.init``; raises :class:`NodeError` on a start-up
        error (having destroyed what it made).
    name : str
        The executable, for the messages before a node exists.
    specs_by_node : dict
        Node name -> ParamSpecs of the nodes this process runs.
    args : list of str, optional
        The command line (default ``sys.argv``).

    Returns
    -------
    int
        0 on Ctrl-C or external shutdown, 1 when a node raised
        :class:`NodeError` or the command line's parameters were refused
        (one line naming the file and the parameter, no traceback).
    """
    args = sys.argv if args is None else args
    if not init_rclpy(args, name, specs_by_node):
        return 1
    nodes = []
    try:
        nodes = list(make_nodes(args))
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NodeError as exc:
        (nodes[0].get_logger() if len(nodes) == 1 else rclpy.logging.get_logger(name)).error(
            str(exc)
        )
        return 1
    except Exception:
        if rclpy.ok():  # not a shutdown request tearing a callback down: a real error
            raise
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_node(node_cls, args=None, **node_kwargs) -> int:
    """:func:`run_nodes` of one ``node_cls(**node_kwargs)``, the command line's ``-p`` winning over its files."""
    name = getattr(node_cls, "NODE_NAME", node_cls.__name__)
    extra = list(node_kwargs.pop("parameter_overrides", []))

    def make(argv):
        return [
            node_cls(parameter_overrides=command_line_overrides(argv, name) + extra, **node_kwargs)
        ]

    return run_nodes(make, name, {name: node_cls.PARAMS}, args)
