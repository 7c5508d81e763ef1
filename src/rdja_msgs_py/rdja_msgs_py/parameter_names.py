"""Parameter names and parameter files a node is started with: unknown names and bad files are errors.

rclpy keeps a ``-p name:=value`` or a ``--params-file`` entry that the node never declares in
``node._parameter_overrides`` and says nothing: a misspelt ``Kdd: 100`` silently leaves Kd at its
default. :func:`unknown_parameters` lists such names once the node has declared its parameters, and
:func:`check_parameter_names` turns them into a :class:`StartupError` that names them.

Not counted as unknown:

* ROS's own parameters (``use_sim_time``, ``start_type_description_service``) and ``qos_overrides.*``,
  which rclpy declares when a publisher or subscription asks for them;
* names that come only from a wildcard section (``/**:``) of a parameter file: one file serves every node
  of a graph (``rdja-stack --params``), so a wildcard section may hold parameters of other nodes. A name
  in the node's own section, or given with ``-p``, must be the node's.

A parameter file with a YAML error is found before ``rclpy.init`` reads it (rcl would raise a
multi-line error and log another), so a node started directly says in one line which file and line.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import yaml
from rclpy.node import Node

__all__ = ["ROS_OWN_PARAMETERS", "check_parameter_names", "params_file_error", "params_files", "unknown_parameters"]

#: Parameters every rclpy node declares itself.
ROS_OWN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
_ROS_OWN_PREFIXES = ("qos_overrides.",)


def _ros_args(args: Sequence[str]) -> Iterator[tuple[str, str]]:
    """(flag, value) pairs of ``--params-file`` and ``-p``/``--param`` inside ``--ros-args`` sections."""
    inside = False
    it = iter(args)
    for a in it:
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a in ("--params-file", "-p", "--param"):
            value = next(it, None)
            if value is not None:
                yield a, value


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of a command line, in order."""
    return [v for flag, v in _ros_args(args) if flag == "--params-file"]


def params_file_error(path: str) -> str | None:
    """Why the parameter file ``path`` cannot be read as YAML (file and line), or None."""
    try:
        with open(path, encoding="utf-8") as f:
            yaml.safe_load(f)
    except OSError as exc:
        return f"cannot read the parameter file {path}: {exc.strerror or exc}"
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        return f"parameter file {path}:{where}: YAML error: {problem}"
    return None


def _flat(prefix: str, value: Any) -> Iterator[str]:
    if isinstance(value, Mapping):
        for k, v in value.items():
            yield from _flat(f"{prefix}.{k}" if prefix else str(k), v)
    else:
        yield prefix


def _file_names(path: str) -> tuple[set[str], set[str]]:
    """(names in wildcard sections, names in named sections) of a parameter file."""
    wild: set[str] = set()
    named: set[str] = set()
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return wild, named
    if not isinstance(data, Mapping):
        return wild, named
    for section, body in data.items():
        params = body.get("ros__parameters") if isinstance(body, Mapping) else None
        if isinstance(params, Mapping):
            (wild if "*" in str(section) else named).update(_flat("", params))
    return wild, named


def unknown_parameters(node: Node, args: Sequence[str] | None) -> list[str]:
    """Names given to ``node`` (``-p``, ``--params-file``) that it has not declared, sorted."""
    overrides: Mapping[str, Any] = getattr(node, "_parameter_overrides", {}) or {}
    declared = set(node._parameters)
    wildcard_only: set[str] = set()
    if args is not None:
        explicit: set[str] = set()
        for flag, value in _ros_args(args):
            if flag == "--params-file":
                wild, named = _file_names(value)
                wildcard_only |= wild
                explicit |= named
            else:
                explicit.add(value.split(":=", 1)[0].rsplit(":", 1)[-1])
        wildcard_only -= explicit
    return sorted(n for n in overrides
                  if n not in declared and n not in ROS_OWN_PARAMETERS and n not in wildcard_only
                  and not n.startswith(_ROS_OWN_PREFIXES))


def check_parameter_names(node: Node, args: Sequence[str] | None, error: type[Exception]) -> None:
    """Raise ``error`` naming every parameter given to ``node`` that it does not have."""
    unknown = unknown_parameters(node, args)
    if unknown:
        known = ", ".join(sorted(n for n in node._parameters if n not in ROS_OWN_PARAMETERS))
        names = ", ".join(repr(n) for n in unknown)
        raise error(f"unknown parameter{'s' if len(unknown) > 1 else ''} {names} for {node.get_name()} "
                    f"(its parameters: {known})")
