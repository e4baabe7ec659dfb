"""A parsed scenario back to the file format (``Scenario.to_dict``) and validated
copies with some values changed (``Scenario.with_overrides``).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Mapping, NoReturn

from ..errors import ScenarioError
from .registry import GAINS, ROBOT_MODELS
from .spec import EventSpec, ObstacleSpec, RobotSpec, Scenario, SimulationSpec, TaskSpec
from .yamltree import describe, did_you_mean


def _plain(obj: Any) -> Any:
    if isinstance(obj, (tuple, list)):
        return [_plain(x) for x in obj]
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    return obj


def _task_dict(t: TaskSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"name": t.name, "kind": t.kind, "robots": list(t.robots), "level": t.level}
    out.update(_plain(t.params))
    g = t.gain
    model = GAINS[g.type].model
    assert model is not None  # every gain type has its keys
    out["gain"] = {k: getattr(g, k) for k in model.keys() if getattr(g, k, None) is not None}
    a = t.activation
    if a.mode == "window":
        out["active"] = {"start": a.start, "end": a.end}
    elif a.mode == "trigger":
        out["trigger"] = {"policy": a.policy, "activation_distance": a.activation_distance}
    out["transition"] = {"shape": t.transition.shape, "duration": t.transition.duration}
    out["damping"] = t.damping
    if t.yield_to:
        out["yield_to"] = list(t.yield_to)
    if t.rejoin_time is not None:
        out["rejoin_time"] = t.rejoin_time
    if t.barrier is not None:
        out["barrier"] = {"gamma": t.barrier}
    return out


def _robot_dict(r: RobotSpec) -> dict[str, Any]:
    model = ROBOT_MODELS[r.model].model
    assert model is not None  # every robot model has its keys
    out: dict[str, Any] = {}
    for k in model.keys():
        if k == "pose":
            out[k] = list(r.pose[:2]) if r.model == "single_integrator" else list(r.pose)
        elif k == "max_wheel_speed":
            out[k] = r.max_wheel_speed
        elif k == "limits":
            if r.limits is not None:
                out[k] = dataclasses.asdict(r.limits)
        elif getattr(r, k, None) is not None:
            out[k] = getattr(r, k)
    return out


def _obstacle_dict(o: ObstacleSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"name": o.name, "position": list(o.position), "safety_distance": o.safety_distance}
    if o.motion == "velocity":
        out["velocity"] = list(o.velocity or ())
    elif o.motion == "waypoints":
        out["waypoints"] = [list(p) for p in (o.waypoints or ())[1:]]
        if o.speed is not None:  # as written: the times follow from the speed
            out["speed"] = o.speed
        else:
            out["times"] = list((o.times or ())[1:])
    return out


def _event_dict(e: EventSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"at": e.at}
    if e.edit == "swap":
        out["swap"] = list(e.tasks)
    elif e.edit == "remove":
        out["remove"] = e.tasks[0]
    else:
        out["insert"] = _task_dict(e.insert[0])
    out["duration"] = e.duration
    out["shape"] = e.shape
    return out


def _simulation_dict(sim: SimulationSpec) -> dict[str, Any]:
    return {"duration": sim.duration, "dt": sim.dt, "control_period": sim.control_period,
            "integrator": sim.integrator, "seed": sim.seed, "transition_cap": sim.transition_cap}


def _to_dict(s: Scenario) -> dict[str, Any]:
    sim = s.simulation
    out: dict[str, Any] = {
        "name": s.name,
        "description": s.description,
        "robots": [_robot_dict(r) for r in s.robots],
        "obstacles": [_obstacle_dict(o) for o in s.obstacles],
        "tasks": [_task_dict(t) for t in s.tasks],
        "simulation": _simulation_dict(sim),
        "levels": {str(lv.level): {"damping": lv.damping} for lv in s.levels},
    }
    if s.events:
        out["events"] = [_event_dict(e) for e in s.events]
    return out


# --------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------

_NAMED_LISTS = ("robots", "obstacles", "tasks")


def _with_overrides(s: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    if not isinstance(overrides, Mapping):
        raise ScenarioError(f"expected overrides as a mapping {{'dotted.path': value}}, got "
                            f"{type(overrides).__name__}", path=s.source)
    doc = _to_dict(s)
    label = f"{s.source or '<scenario>'} (overrides)"
    for path, value in overrides.items():
        if not isinstance(path, str) or not path.strip():
            raise ScenarioError(f"expected a dotted path such as 'tasks.<name>.gain.tf', got {path!r}", path=label)
        _set_path(doc, path, copy.deepcopy(_plain(value)), label)
    from .loader import parse_dict  # the loader builds on this module

    return parse_dict(doc, source=s.source, name=s.name, label=label)


def _set_path(doc: dict[str, Any], path: str, value: Any, label: str) -> None:
    parts = path.split(".")
    node: Any = doc
    walked: list[str] = []

    def bad(message: str) -> NoReturn:
        raise ScenarioError(message, path=label, key=path)

    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        here = ".".join(walked)
        if isinstance(node, list):
            names = [item.get("name") for item in node if isinstance(item, dict)]
            if part not in names:
                bad(f"no {here.rstrip('s') if here in _NAMED_LISTS else 'entry'} named {part!r} in {here}"
                    f"{did_you_mean(part, names)} ({here}: {', '.join(map(str, names)) or 'none'})")
            if last:
                bad(f"a whole entry of {here} cannot be replaced; give a key below it ({path}.<key>)")
            node = node[names.index(part)]
        elif isinstance(node, dict):
            key: Any = part
            if here == "levels":
                if not part.isdigit():
                    bad(f"expected a level number after 'levels.', got {part!r}")
                if key not in node:
                    bad(f"level {part} has no tasks (levels: {', '.join(str(k) for k in node)})")
            if last:
                if value is None:
                    node.pop(key, None)
                else:
                    node[key] = value
                return
            if key not in node:
                if walked == [] or not _known_key(doc, walked, part):
                    pool = list(node) + _schema_keys(doc, walked)
                    bad(f"unknown key {part!r} in {here or 'a scenario'}{did_you_mean(part, pool)} "
                        f"(valid keys: {', '.join(dict.fromkeys(map(str, pool)))})")
                node[key] = {}
            node = node[key]
        else:
            bad(f"{here} is a value ({describe(node)}), not a mapping: nothing below it to change")
        walked.append(part)


def _schema_keys(doc: dict[str, Any], walked: list[str]) -> list[str]:
    """Keys the schema allows at ``walked`` (for suggestions)."""
    from .models import document_model as _dm
    if not walked:
        return _dm().keys()
    if walked == ["simulation"]:
        return list(_dm().model_fields["simulation"].annotation.keys())
    return []


def _known_key(doc: dict[str, Any], walked: list[str], part: str) -> bool:
    """Whether an absent ``part`` may be created at ``walked`` (a mapping the schema knows)."""
    if len(walked) == 2 and walked[0] in _NAMED_LISTS:
        return True  # checked by the schema when parsed
    if len(walked) >= 3 and walked[0] == "tasks":
        return True
    return part in _schema_keys(doc, walked)


