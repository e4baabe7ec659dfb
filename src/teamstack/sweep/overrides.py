"""Applying a run's values (scenario path -> value) to the parsed scenario, in memory.

:meth:`Scenario.with_overrides` does this with full validation when the
scenario model provides it: the whole scenario back to its document, the
values set, the document parsed again (schema, tasks, levels, events). That
takes about 2 ms, as long as a sixth of a run of Experiment 1, so
:func:`apply_overrides` first tries a shortcut for the values that nothing
else in a scenario is derived from (:data:`LOCAL_KEYS`: a robot's initial
pose, an obstacle's position, the simulation seed): it validates only the
entries that change, with the same models and builders the loader uses
(``scenario/validate.py``), and replaces them in the parsed scenario. Any
other path, or a value those entries refuse, goes the full way, so a
refused value gets the loader's own message; the result is equal to
``with_overrides``'s either way (``tests/test_sweep.py``). For a scenario
tree without it (the dataclass tree of teamstack 0.1), the fallback below
replaces the fields by path with :func:`dataclasses.replace` and converts the
values to the field's form; range checks are then left to the simulation (a
run that fails is recorded as failed).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Dict, Mapping, Optional

from ..errors import ScenarioError

__all__ = ["apply_overrides", "LOCAL_KEYS"]

LOCAL_KEYS = {"robots": ("pose",), "obstacles": ("position",), "simulation": ("seed",)}
"""Keys (by section) whose values only their own entry depends on: the tasks, levels and events
of a scenario are built without them (an obstacle task reads its obstacle's safety distance, not
its position), so an entry validated alone with a new value gives the scenario a full parse
would give."""


def apply_overrides(scenario: Any, overrides: Mapping[str, Any]) -> Any:
    """A copy of ``scenario`` with ``overrides`` (``{"tasks.goal_R1.gain.tf": 40, ...}``) applied."""
    if not overrides:
        return scenario
    method = getattr(scenario, "with_overrides", None)
    if method is not None:
        local = _local_overrides(scenario, overrides)
        return local if local is not None else method(dict(overrides))
    for path, value in overrides.items():
        scenario = _replace_path(scenario, path, value)
    return scenario


def _local_overrides(scenario: Any, overrides: Mapping[str, Any]) -> Optional[Any]:
    """``scenario`` with ``overrides`` applied entry by entry, or None when a path is not one of
    :data:`LOCAL_KEYS` or an entry refuses its values (then the full parse reports it)."""
    from ..scenario.models import Obstacle, Simulation
    from ..scenario.registry import ROBOT_MODELS
    from ..scenario.serialize import _obstacle_dict, _plain, _robot_dict, _simulation_dict
    from ..scenario.validate import _obstacle_spec, _robot_spec

    entries: Dict[tuple, Dict[str, Any]] = {}
    for path, value in overrides.items():
        parts = path.split(".") if isinstance(path, str) else []
        if parts[:1] == ["simulation"] and len(parts) == 2 and parts[1] in LOCAL_KEYS["simulation"]:
            entries.setdefault(("simulation", ""), {})[parts[1]] = value
        elif len(parts) == 3 and parts[0] in ("robots", "obstacles") and parts[2] in LOCAL_KEYS[parts[0]]:
            entries.setdefault((parts[0], parts[1]), {})[parts[2]] = value
        else:
            return None
    robots, obstacles, simulation = list(scenario.robots), list(scenario.obstacles), scenario.simulation
    try:
        for (section, name), values in entries.items():
            changed = {k: copy.deepcopy(_plain(v)) for k, v in values.items()}
            if any(v is None for v in changed.values()):
                return None  # None removes a key: the full parse applies its default
            if section == "simulation":
                sim = Simulation.model_validate({**_simulation_dict(simulation), **changed})
                simulation = dataclasses.replace(simulation, seed=sim.seed)
                continue
            items = robots if section == "robots" else obstacles
            index = next((i for i, item in enumerate(items) if item.name == name), None)
            if index is None:
                return None
            if section == "robots":
                old = robots[index]
                model = ROBOT_MODELS[old.model].model
                if model is None:
                    return None
                robot = model.model_validate({**_robot_dict(old), **changed})
                robots[index] = dataclasses.replace(old, pose=_robot_spec(robot).pose)
            else:
                obstacles[index] = _obstacle_spec(Obstacle.model_validate({**_obstacle_dict(obstacles[index]),
                                                                           **changed}))
    except Exception:  # noqa: BLE001 - refused here: the full parse gives the loader's message
        return None
    # a parsed copy has no variants (Scenario.with_overrides parses its to_dict(), which has none)
    return dataclasses.replace(scenario, robots=tuple(robots), obstacles=tuple(obstacles), simulation=simulation,
                               variants=())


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
