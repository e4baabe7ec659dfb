"""Applying a run's values (scenario path -> value) to the parsed scenario, in memory.

:meth:`Scenario.with_overrides` does this with full validation when the
scenario model provides it; :func:`apply_overrides` uses it. For a scenario
tree without it (the dataclass tree of teamstack 0.1), the fallback below
replaces the fields by path with :func:`dataclasses.replace` and converts the
values to the field's form; range checks are then left to the simulation (a
run that fails is recorded as failed).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, Mapping

from ..errors import ScenarioError

__all__ = ["apply_overrides"]


def apply_overrides(scenario: Any, overrides: Mapping[str, Any]) -> Any:
    """A copy of ``scenario`` with ``overrides`` (``{"tasks.goal_R1.gain.tf": 40, ...}``) applied."""
    if not overrides:
        return scenario
    method = getattr(scenario, "with_overrides", None)
    if method is not None:
        return method(dict(overrides))
    for path, value in overrides.items():
        scenario = _replace_path(scenario, path, value)
    return scenario


def _convert(old: Any, value: Any, path: str) -> Any:
    if isinstance(old, tuple):
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"expected a list like {list(old)}, got {value!r}", key=path)
        if old and isinstance(old[0], tuple):
            return tuple(tuple(float(x) for x in v) for v in value)
        return tuple(float(x) if not isinstance(x, str) else x for x in value)
    if isinstance(old, bool) or isinstance(value, bool):
        if not isinstance(value, bool) or not isinstance(old, bool):
            raise ScenarioError(f"expected a value like {old!r}, got {value!r}", key=path)
        return value
    if isinstance(old, int) and not isinstance(old, bool):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ScenarioError(f"expected an integer, got {value!r}", key=path)
        return value
    if isinstance(old, float) or old is None:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if old is None:
            return tuple(value) if isinstance(value, list) else value
        raise ScenarioError(f"expected a number, got {value!r}", key=path)
    if isinstance(old, str):
        if not isinstance(value, str):
            raise ScenarioError(f"expected a string, got {value!r}", key=path)
        return value
    return value


def _set(obj: Any, keys: list, value: Any, path: str) -> Any:
    key = keys[0]
    if isinstance(obj, dict):
        if key not in obj:
            raise ScenarioError(f"unknown key {key!r}", key=path)
        changed = dict(obj)
        changed[key] = _set(obj[key], keys[1:], value, path) if len(keys) > 1 else _convert(obj[key], value, path)
        return changed
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise ScenarioError(f"cannot set {key!r} on {obj!r}", key=path)
    names = {f.name for f in dataclasses.fields(obj)}
    if key not in names:
        params = getattr(obj, "params", None)
        if isinstance(params, dict) and key in params:
            return dataclasses.replace(obj, params=_set(params, keys, value, path))
        raise ScenarioError(f"unknown key {key!r}", key=path)
    old = getattr(obj, key)
    if len(keys) > 1:
        return dataclasses.replace(obj, **{key: _set(old, keys[1:], value, path)})
    new = _convert(old, value, path)
    if key == "pose" and len(new) == 2:
        new = (new[0], new[1], 0.0)
    changes: Dict[str, Any] = {key: new}
    waypoints = getattr(obj, "waypoints", None)  # an obstacle's path starts at its position
    if key == "position" and waypoints:
        changes["waypoints"] = (tuple(new),) + tuple(waypoints[1:])
    return dataclasses.replace(obj, **changes)


def _replace_path(scenario: Any, path: str, value: Any) -> Any:
    parts = path.split(".")
    section = parts[0]
    if section in ("robots", "obstacles", "tasks"):
        items = list(getattr(scenario, section))
        for i, item in enumerate(items):
            if item.name == parts[1]:
                items[i] = _set(item, parts[2:], value, path)
                return dataclasses.replace(scenario, **{section: tuple(items)})
        raise ScenarioError(f"no {section[:-1]} named {parts[1]!r}", key=path)
    if section == "levels":
        items = list(scenario.levels)
        for i, item in enumerate(items):
            if str(item.level) == parts[1]:
                items[i] = _set(item, parts[2:], value, path)
                return dataclasses.replace(scenario, levels=tuple(items))
        raise ScenarioError(f"no level {parts[1]}", key=path)
    if section == "simulation":
        return dataclasses.replace(scenario, simulation=_set(scenario.simulation, parts[1:], value, path))
    raise ScenarioError("unknown section", key=path)
