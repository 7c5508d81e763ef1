"""Reading configuration YAML files: preset lookup and typed, validated access to nested keys.

Shared by the parameter sets (this package) and the hardware files (rdja_drivers): a value that is
missing, of the wrong type, non-finite or out of range raises :class:`ParameterError` (or the caller's
subclass) naming the file and the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

__all__ = ["ParameterError", "YamlReader", "config_names", "find_config", "read_yaml"]


class ParameterError(ValueError):
    """A parameter file or value that cannot describe a physical system."""


def config_names(package: str, folder: str = "config") -> list[str]:
    """Names (file stems) of the YAML presets a package ships in ``<package>/<folder>/``."""
    base = Path(str(resources.files(package) / folder))
    return sorted(p.stem for p in base.glob("*.yaml"))


def find_config(package: str, name: str, what: str, error: type[ParameterError] = ParameterError,
                folder: str = "config") -> Path:
    """Path of a YAML configuration: a preset name shipped with ``package`` or a file path.

    ``what`` names the kind of file in the error ("parameter set", "hardware").
    """
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise error(f"{name}: no such {what} file")
        return p
    candidate = Path(str(resources.files(package) / folder / f"{name}.yaml"))
    if not candidate.is_file():
        raise error(f"unknown {what} {name!r}; presets: {', '.join(config_names(package, folder))}")
    return candidate


class YamlReader:
    """Typed access to nested YAML keys, with errors that name the file and the field."""

    def __init__(self, data: Mapping[str, Any], source: str,
                 error: type[ParameterError] = ParameterError) -> None:
        self.data = data
        self.source = source
        self.error = error
        self._read: set[str] = set()     # keys whose whole value was taken
        self._listed: set[str] = set()   # mappings whose entries are read one by one

    def fail(self, key: str, why: str) -> ParameterError:
        """The error to raise for ``key``: "<file>: <key>: <why>"."""
        return self.error(f"{self.source}: {key}: {why}")

    def raw(self, key: str, whole: bool = True) -> Any:
        """The value at ``key`` (dotted path). ``whole``: the caller takes the whole value; else (a mapping
        whose entries are read one by one) the entries still count as unread until they are."""
        node: Any = self.data
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                raise self.fail(key, "missing")
            node = node[part]
        (self._read if whole else self._listed).add(key)
        return node

    def unknown_keys(self) -> list[str]:
        """The keys of the file that nothing has read (nor read anything below), in file order."""
        known = self._read | self._listed
        for key in self._read | self._listed:
            parts = key.split(".")
            known.update(".".join(parts[:i]) for i in range(1, len(parts)))
        out: list[str] = []

        def walk(node: Mapping[str, Any], prefix: str) -> None:
            for name, value in node.items():
                key = f"{prefix}{name}"
                if key not in known:
                    out.append(key)
                elif isinstance(value, Mapping) and key not in self._read:
                    walk(value, key + ".")

        walk(self.data, "")
        return out

    def reject_unknown_keys(self) -> None:
        """Raise the error for the first key nothing has read (a misspelt or unsupported key)."""
        unknown = self.unknown_keys()
        if unknown:
            more = f" (and {', '.join(unknown[1:])})" if len(unknown) > 1 else ""
            raise self.fail(unknown[0], f"unknown key{more}: not a field of this file; check its spelling")

    def has(self, key: str) -> bool:
        try:
            self.raw(key)
        except ParameterError:
            return False
        return True

    def number(self, key: str, *, low: float | None = None, strict: bool = False,
               high: float | None = None) -> float:
        value = self.raw(key)
        if isinstance(value, str):  # YAML 1.1 reads "1.92e5" (no dot or exponent sign) as a string
            try:
                value = float(value)
            except ValueError:
                raise self.fail(key, f"must be a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(key, f"must be finite, got {value!r}")
        if low is not None and (x <= low if strict else x < low):
            raise self.fail(key, f"must be {'>' if strict else '>='} {low:g}, got {x:g}")
        if high is not None and x > high:
            raise self.fail(key, f"must be <= {high:g}, got {x:g}")
        return x

    def positive(self, key: str) -> float:
        return self.number(key, low=0.0, strict=True)

    def integer(self, key: str, *, low: int = 0) -> int:
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise self.fail(key, f"must be an integer >= {low}, got {value!r}")
        return int(value)

    def text(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(key)
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a non-empty string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def numbers(self, key: str) -> dict[str, float]:
        node = self.raw(key)
        if not isinstance(node, Mapping):
            raise self.fail(key, "must be a mapping of numbers")
        return {str(k): self.number(f"{key}.{k}") for k in node}


def read_yaml(path: Path, error: type[ParameterError] = ParameterError) -> dict[str, Any]:
    """The mapping at the top of a YAML file."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise error(f"{path}: cannot read: {exc}") from exc
    if not isinstance(data, dict):
        raise error(f"{path}: must hold a mapping, got {type(data).__name__}")
    return data
