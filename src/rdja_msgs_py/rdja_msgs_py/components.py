"""Nodes as components: how a package registers its nodes and a composed container finds and runs them.

The ROS 2 way (rclcpp_components): a package lists its node classes in the ament index under the
resource type :data:`RESOURCE_TYPE` (``share/ament_index/resource_index/rdja_components/<package>``,
installed by its setup.py), one ``name = module:Class`` a line; a container looks the name up
(:func:`find_component`) and imports the class at run time, so it needs no import of the package that
holds it (rdja_control's container loads rdja_drivers' driver this way, as the layering requires).

A component class is an rclpy ``Node`` built with no arguments by its own ``main()``, and with
``composed=True`` by a composed container (its name, parameters and remappings come from the process's
``--ros-args``, node-scoped ones included). Composed, a node subscribes none of the per-sample topics: the
container builds the control loop (``rdja_control.composed.loop``) from what the nodes hand it and installs
it on the driver (:class:`rdja_msgs_py.loop.LoopHost`), whose master runs it at every SYNC; the nodes keep
their parameters, services, diagnostics and publishers. :class:`Component` is what a container calls
beyond that, when the class has it: :meth:`~Component.compose_start` once every node of the process exists
(the driver configures and activates its drives there, as its ``main()`` does), and
:meth:`~Component.release` before the nodes are destroyed (the driver disables the drives).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

__all__ = ["RESOURCE_TYPE", "Component", "ComponentEntry", "ComponentError", "find_component", "parse_resource",
           "registered_components"]

#: The ament index resource type under which packages list their components.
RESOURCE_TYPE = "rdja_components"


class ComponentError(LookupError):
    """A component that is not registered, or whose class cannot be loaded; the message says which."""


@runtime_checkable
class Component(Protocol):
    """The optional hooks of a component (see the module)."""

    def compose_start(self) -> None: ...

    def release(self) -> None: ...


@dataclass(frozen=True)
class ComponentEntry:
    """One registered component: its name, the package that registers it, and ``module:Class``."""

    name: str
    package: str
    target: str

    def load(self) -> type[Any]:
        """The component's class, imported now."""
        module, _, cls = self.target.partition(":")
        try:
            loaded: type[Any] = getattr(importlib.import_module(module), cls)
            return loaded
        except (ImportError, AttributeError) as exc:
            raise ComponentError(f"component {self.name!r} of {self.package}: cannot load {self.target}: "
                                 f"{exc}") from exc


def parse_resource(package: str, text: str) -> list[ComponentEntry]:
    """The entries of one package's resource file (``name = module:Class`` lines; # comments)."""
    out = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, target = (x.strip() for x in line.partition("="))
        if not (sep and name and ":" in target):
            raise ComponentError(f"{RESOURCE_TYPE} of {package}, line {n}: expected 'name = module:Class', "
                                 f"got {line!r}")
        out.append(ComponentEntry(name, package, target))
    return out


def registered_components() -> list[ComponentEntry]:
    """Every component registered in the ament index (AMENT_PREFIX_PATH), by package, in file order."""
    from ament_index_python.resources import get_resource, get_resources

    out: list[ComponentEntry] = []
    for package in sorted(get_resources(RESOURCE_TYPE)):
        text, _ = get_resource(RESOURCE_TYPE, package)
        out.extend(parse_resource(package, text))
    return out


def find_component(name: str) -> ComponentEntry:
    """The component registered as ``name`` in the ament index (AMENT_PREFIX_PATH)."""
    entries = registered_components()
    for entry in entries:
        if entry.name == name:
            return entry
    known = [entry.name for entry in entries]
    raise ComponentError(f"no component {name!r} in the ament index (registered: {', '.join(known) or 'none'}); "
                         "build the workspace ('make build') and source install/setup.bash")
