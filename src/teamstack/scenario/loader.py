"""Scenario files: loading, validation and the parsed scenario tree.

A scenario is a YAML file describing a team of planar robots, the obstacles
around them, a strict hierarchy of tasks, edits of that hierarchy at given
times (events) and the simulation settings. The file is read line-aware
(:mod:`~teamstack.scenario.yamltree`), validated against the schema built
from the registries (:mod:`~teamstack.scenario.models`,
:mod:`~teamstack.scenario.registry`; pydantic v2), checked across sections
(robot and obstacle names, expansion of multi-robot tasks, triggers) and
turned into a tree of frozen dataclasses with every default filled in, so the
simulation builds the controller without further checks.

The file format is documented in ``docs/scenarios.md``. A file may list
``variants`` (other runs with a few changes deep-merged into the base);
:func:`load_scenario` returns the base scenario with
:attr:`Scenario.variants` holding each variant, fully parsed and validated.

Every problem with a file is reported as a single
:class:`~teamstack.errors.ScenarioError` whose message names the file, the
1-based line, the dotted key (``tasks[2].gain.tf``; list indices are
0-based), what was expected and what was given. Nothing else is raised on a
bad file. Questionable but valid settings (a TBG gain too sharp for the
control period) emit a :class:`~teamstack.errors.ScenarioWarning`.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import re
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, NoReturn, Sequence

import yaml
from pydantic import ValidationError

from .. import _core
from ..errors import RobotIndexError, ScenarioError, ScenarioWarning
from . import facts
from .facts import (DEFAULT_ALPHA, DEFAULT_ALPHA0, DEFAULT_DELTA, DEFAULT_DT, DEFAULT_LOOKAHEAD,
                    DEFAULT_TRANSITION_CAP, TBG_PEAK)
from .models import ALL, BETWEEN, Variant, document_model, json_schema
from .registry import (GAINS, MOTIONS, POLICIES, PRESETS as _PRESET_REGISTRY, ROBOT_MODELS, TASK_KINDS, TaskContext)
from .schema import ERROR_TYPE, a as _a, fmt as _fmt
from .yamltree import Invalid, Loader, Node, compose, describe, did_you_mean, fail, to_plain


__all__ = [
    "Scenario",
    "RobotSpec",
    "ObstacleSpec",
    "TaskSpec",
    "GainSpec",
    "ActivationSpec",
    "TransitionSpec",
    "LevelSpec",
    "SimulationSpec",
    "EventSpec",
    "ScenarioWarning",
    "load_scenario",
    "parse_scenario",
    "parse_dict",
    "validate_file",
    "list_scenarios",
    "json_schema",
    "MODELS",
    "PRESETS",
    "TASK_KINDS",
    "BASE_RUN",
    "BETWEEN",
]

MODELS: tuple[str, ...] = ROBOT_MODELS.names()
"""Robot kinematic models (the names of :data:`~teamstack.scenario.registry.ROBOT_MODELS`)."""

PRESETS: dict[str, dict[str, float]] = {e.name: dict(e.meta) for e in _PRESET_REGISTRY}
"""Unicycle presets from the core: wheel geometry and wheel-speed limit, in m and m/s."""

_VARIANT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z")
BASE_RUN = "base"
"""Name of the unchanged scenario among its variants (reserved)."""
_FILE_SUFFIXES = (".png", ".pdf", ".svg", ".eps", ".npz", ".json", ".csv", ".gif", ".mp4", ".yaml", ".yml")


# --------------------------------------------------------------------------
# The parsed scenario
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class LimitsSpec:
    """Limits of a robot that no task can override (``limits:`` at the top level and per
    robot, the robot's keys overriding). ``max_speed`` [m/s] of the controlled point (a
    polygon of ``sides`` sides ``inscribed`` in the disc, ``circumscribed`` about it, or the
    exact ``box``), ``max_acceleration`` [m/s²] (|q̇ − q̇_prev| ≤ a Δt, same shape), ``wheels``:
    the exact wheel-speed rows of a unicycle from its ``max_wheel_speed``. None: no limit."""

    max_speed: float | None = None
    max_acceleration: float | None = None
    shape: str = "inscribed"
    sides: int = int(_core.DEFAULT_LIMIT_SIDES)
    wheels: bool = True


@dataclass(frozen=True)
class RobotSpec:
    """One robot of the team.

    ``pose`` is ``(x, y, theta)`` in m, m, rad; for a unicycle it is the axle
    centre (the controlled point lies ``lookahead`` ahead of it), for a single
    integrator theta is 0. Unicycle-only fields are ``None``/0 for single
    integrators (``lookahead`` is 0: the controlled point is the robot).
    """

    name: str
    model: str
    pose: tuple[float, float, float]
    lookahead: float = DEFAULT_LOOKAHEAD
    axle_length: float | None = None
    wheel_diameter: float | None = None
    max_wheel_speed: float | None = None
    wheel_time_constant: float = 0.0
    preset: str | None = None
    radius: float = 0.0
    """Body radius [m] about the axle centre (unicycle) or the robot (single integrator)."""
    limits: LimitsSpec | None = None
    """Its limits (the top-level ``limits`` merged with its own), or None."""


@dataclass(frozen=True)
class ObstacleSpec:
    """A point obstacle; robots must stay ``safety_distance`` away from it.

    ``motion`` is ``'static'``, ``'velocity'`` (``position + velocity * t``)
    or ``'waypoints'``: piecewise-linear through ``waypoints`` at ``times``
    (``waypoints[0]`` is ``position`` and ``times[0]`` is 0), holding the last
    waypoint afterwards.
    """

    name: str
    position: tuple[float, float]
    safety_distance: float
    motion: str = "static"
    velocity: tuple[float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] | None = None
    times: tuple[float, ...] | None = None

    def path(self) -> Any:
        """The core's reference path of the obstacle (a :class:`teamstack.Path`), from its motion's entry."""
        return MOTIONS[self.motion].build(self)

    def position_at(self, t: float) -> tuple[float, float]:
        """Reference position of the obstacle at time ``t`` [s] (evaluated by the core)."""
        p = self.path().position(float(t))
        return (float(p[0]), float(p[1]))

    def velocity_at(self, t: float) -> tuple[float, float]:
        """Reference velocity of the obstacle at time ``t`` [m/s] (evaluated by the core).

        On a waypoint time the velocity of the segment that starts there is
        returned (right limit); before ``times[0]`` and after the last
        waypoint it is zero.
        """
        v = self.path().velocity(float(t))
        return (float(v[0]), float(v[1]))


@dataclass(frozen=True)
class GainSpec:
    """Gain of a task: ``constant`` (ė* = -alpha e) or ``tbg`` (docs/design.md#gains).

    For a constant gain ``t0``/``tf`` are ``None``; for a TBG gain ``alpha``
    is ``None``. ``alpha0`` and ``delta`` always hold a value.
    """

    type: str = "constant"
    alpha: float | None = DEFAULT_ALPHA
    t0: float | None = None
    tf: float | None = None
    alpha0: float = DEFAULT_ALPHA0
    delta: float = DEFAULT_DELTA


@dataclass(frozen=True)
class ActivationSpec:
    """When a task is active.

    ``always``; ``window`` (active from ``start`` to ``end`` [s], either may
    be ``None`` = unbounded); or ``trigger`` (state-based switching of
    obstacle and pair-avoidance tasks with ``policy`` ``'early'`` or
    ``'paper'`` and ``activation_distance`` [m], docs/design.md#switching).
    """

    mode: str = "always"
    start: float | None = None
    end: float | None = None
    policy: str | None = None
    activation_distance: float | None = None


@dataclass(frozen=True)
class TransitionSpec:
    """Shape and duration [s] of a task's activation ramps.

    Normalised: ``shape == 'abrupt'`` if and only if ``duration == 0``.
    """

    shape: str = "abrupt"
    duration: float = 0.0


@dataclass(frozen=True)
class TaskSpec:
    """One task of the hierarchy (after expansion of multi-robot shorthands).

    ``params`` holds the kind-specific values, validated and normalised:

    ============== ==================================================
    circle         ``center`` (x, y), ``radius``
    obstacle       ``obstacle`` (name of an :class:`ObstacleSpec`)
    pair_avoidance ``safety_distance``
    goal           ``target`` (x, y)
    mean           ``target`` (x, y)
    variance       ``target`` (vx, vy)
    adjacent_dist. ``target`` (float)
    ============== ==================================================
    """

    name: str
    kind: str
    robots: tuple[str, ...]
    level: int
    params: dict[str, Any] = field(default_factory=dict, hash=False)
    gain: GainSpec = GainSpec()
    activation: ActivationSpec = ActivationSpec()
    transition: TransitionSpec = TransitionSpec()
    damping: float = 0.0
    yield_to: tuple[str, ...] = ()
    rejoin_time: float | None = None
    barrier: float | None = None
    """Barrier rate γ [1/s] of an avoidance task in barrier form (ė ≥ −γ e), or None."""


@dataclass(frozen=True)
class LevelSpec:
    """A priority level (1 = highest) and its damping factor λ."""

    level: int
    damping: float = 0.0


@dataclass(frozen=True)
class SimulationSpec:
    """Simulation settings (times in s)."""

    duration: float
    dt: float = DEFAULT_DT
    control_period: float = DEFAULT_DT
    integrator: str = "rk4"
    seed: int = 0
    transition_cap: int = DEFAULT_TRANSITION_CAP

    @property
    def control_steps(self) -> int:
        """Integration steps per control period (``control_period / dt``)."""
        return max(1, round(self.control_period / self.dt))


@dataclass(frozen=True)
class EventSpec:
    """An edit of the stack at time ``at`` [s] (see ``docs/scenarios.md``, Events).

    ``edit`` is ``'swap'`` (``tasks`` holds the two names), ``'remove'``
    (``tasks`` holds the name) or ``'insert'`` (``insert`` holds the tasks the
    entry expands to); the transition lasts ``duration`` [s] with ``shape``.
    """

    at: float
    edit: str
    tasks: tuple[str, ...] = ()
    insert: tuple[TaskSpec, ...] = ()
    duration: float = 0.0
    shape: str = "cosine"
    anchor: tuple[str, ...] = ()
    """For an insertion on an existing level: the tasks on that level when it happens
    (the simulation inserts on the level that holds them); empty for a new lowest level."""


@dataclass(frozen=True)
class Scenario:
    """A fully validated scenario.

    ``variants`` holds the file's variants (see ``docs/scenarios.md``) as
    ``(name, description, scenario)`` triples, each ``scenario`` fully parsed
    with the variant's changes applied and named ``"<base name>/<variant>"``;
    it is empty for a file without variants and for a variant itself.
    """

    name: str
    description: str
    source: str | None
    robots: tuple[RobotSpec, ...]
    obstacles: tuple[ObstacleSpec, ...]
    tasks: tuple[TaskSpec, ...]
    simulation: SimulationSpec
    levels: tuple[LevelSpec, ...]
    variants: tuple[tuple[str, str, "Scenario"], ...] = field(default=(), repr=False)
    events: tuple["EventSpec", ...] = ()

    @property
    def variant_names(self) -> tuple[str, ...]:
        """Names of the variants, in file order."""
        return tuple(v[0] for v in self.variants)

    @property
    def task_names(self) -> tuple[str, ...]:
        """Task names (expanded) in file order."""
        return tuple(t.name for t in self.tasks)

    def variant(self, name: str) -> "Scenario":
        """The scenario of variant ``name``.

        Raises
        ------
        ScenarioError
            If there is no variant of that name (the message lists the valid
            names, with a suggestion for a close match).
        """
        for vname, _, scenario in self.variants:
            if vname == name:
                return scenario
        if not self.variants:
            raise ScenarioError(f"scenario {self.name!r} has no variants (asked for {name!r})",
                                path=self.source)
        names = self.variant_names
        hint = ("; 'base' is the scenario itself, not a variant" if name == BASE_RUN
                else did_you_mean(name, names))
        raise ScenarioError(f"scenario {self.name!r} has no variant {name!r}{hint} "
                            f"(variants: {', '.join(names)})", path=self.source)

    @property
    def robot_names(self) -> tuple[str, ...]:
        """Robot names in team order."""
        return tuple(r.name for r in self.robots)

    def robot_index(self, name: str) -> int:
        """Index of robot ``name`` in the team (its block of ``q``).

        Raises
        ------
        RobotIndexError
            If no robot has that name.
        """
        for i, robot in enumerate(self.robots):
            if robot.name == name:
                return i
        raise RobotIndexError(
            f"no robot named {name!r}{did_you_mean(name, self.robot_names)} "
            f"(robots: {', '.join(self.robot_names)})"
        )

    def obstacle(self, name: str) -> ObstacleSpec:
        """The obstacle called ``name``."""
        for o in self.obstacles:
            if o.name == name:
                return o
        names = [o.name for o in self.obstacles]
        raise ScenarioError(f"no obstacle named {name!r}{did_you_mean(name, names)} "
                            f"(obstacles: {', '.join(names) or 'none'})", path=self.source)

    def to_dict(self) -> dict[str, Any]:
        """This scenario in the file format: plain, JSON-serialisable, every default written out.

        ``parse_scenario(yaml.safe_dump(s.to_dict()))`` (or
        ``parse_dict(s.to_dict())``) gives back an equal scenario. Tasks
        appear expanded (one entry per task, under its final name). Variants
        are not included: each variant is a scenario of its own
        (:meth:`variant`), with its own ``to_dict()``.
        """
        return _to_dict(self)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scenario":
        """A validated copy with some values changed, without re-reading the file.

        Keys are dotted paths into :meth:`to_dict`, with tasks, robots and
        obstacles addressed by name: ``{"tasks.goal_R1.gain.tf": 40,
        "robots.R1.pose": [0, 0, 1.57], "obstacles.O1.position": [1, 2],
        "simulation.control_period": 0.02, "levels.2.damping": 0.01}``. A
        value ``None`` removes the key (its default applies). The result is
        checked like a file (a :class:`ScenarioError` names the override's
        path); an unknown path is refused with a suggestion.
        """
        return _with_overrides(self, overrides)


# --------------------------------------------------------------------------
# Scenario -> file format
# --------------------------------------------------------------------------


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


def _to_dict(s: Scenario) -> dict[str, Any]:
    sim = s.simulation
    out: dict[str, Any] = {
        "name": s.name,
        "description": s.description,
        "robots": [_robot_dict(r) for r in s.robots],
        "obstacles": [_obstacle_dict(o) for o in s.obstacles],
        "tasks": [_task_dict(t) for t in s.tasks],
        "simulation": {"duration": sim.duration, "dt": sim.dt, "control_period": sim.control_period,
                       "integrator": sim.integrator, "seed": sim.seed, "transition_cap": sim.transition_cap},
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


# --------------------------------------------------------------------------
# Validation: schema, then the checks across sections
# --------------------------------------------------------------------------

_Warnings = list[tuple[int | None, str, str]]


def _where(root: Node, loc: Sequence[Any], at: Sequence[Any] = ()) -> tuple[int | None, str | None]:
    """Line and dotted key of a location of the plain data (``at``: keys that may be missing)."""
    node = root
    tagged = False
    for step in loc:
        if isinstance(step, bool):
            continue
        if node.kind == "map" and not tagged and _is_tag(node, step):
            tagged = True  # the union tag pydantic puts in the location of a tagged mapping
            continue
        tagged = False
        if node.kind == "map" and step in node.value:
            node = node.value[step]
        elif node.kind == "seq" and isinstance(step, int) and 0 <= step < len(node.value):
            node = node.value[step]
        # anything else is a tag or a schema label pydantic adds to locations
    for step in at:
        if node.kind == "map" and step in node.value:
            node = node.value[step]
        elif node.kind == "seq" and isinstance(step, int) and 0 <= step < len(node.value):
            node = node.value[step]
        elif node.kind == "map" and step in node.removed:
            return node.removed[step], node.child_key(step)
        else:
            return node.line, node.child_key(step) if node.kind == "map" else f"{node.key}[{step}]"
    return node.line, node.key or None


_TAG_KEYS = ("kind", "model", "type")


def _is_tag(node: Node, step: Any) -> bool:
    for k in _TAG_KEYS:
        child = node.value.get(k)
        if child is not None and child.kind == "scalar" and child.value == step:
            return True
    return False


def _fail_at(root: Node, loc: Sequence[Any], message: str) -> NoReturn:
    line, key = _where(root, (), loc)
    raise Invalid(message, line, key)


def _schema_error(root: Node, exc: ValidationError) -> Invalid:
    errors = exc.errors()
    err = errors[0]
    ctx = err.get("ctx") or {}
    if err["type"] == ERROR_TYPE:
        line, key = _where(root, err["loc"], ctx.get("at", ()))
        return Invalid(ctx["message"], line, key)
    # pydantic's own checks (the format's types make these rare): its message, our location
    if err["type"] == "missing":
        line, key = _where(root, err["loc"][:-1], err["loc"][-1:])
        return Invalid(f"missing required key {err['loc'][-1]!r}", line, key)
    line, key = _where(root, err["loc"])
    return Invalid(f"{err['msg'][:1].lower()}{err['msg'][1:]}, got {describe(err.get('input'))}", line, key)


def _validate(root: Node) -> Any:
    try:
        return document_model().model_validate(to_plain(root))
    except ValidationError as exc:
        raise _schema_error(root, exc) from None


def _tbg_warning(gain: GainSpec, control_period: float) -> str | None:
    """The docs/design.md#gains check: warn when (TBG_PEAK Δt / T)^3 > δ."""
    if gain.type != "tbg" or gain.tf is None or gain.t0 is None:
        return None
    span = gain.tf - gain.t0
    needed = (TBG_PEAK * control_period / span) ** 3
    if needed <= gain.delta:
        return None
    peak = TBG_PEAK / (span * gain.delta ** (1.0 / 3.0))
    return (f"TBG gain with tf - t0 = {_fmt(span)} s and delta = {_fmt(gain.delta)}: the sampled loop is "
            f"too coarse for that delta at control_period = {_fmt(control_period)} s (alpha peaks at "
            f"~{peak:.3g} 1/s, alpha_max * control_period = {peak * control_period:.2f}); use "
            f"delta >= {needed:.3g}, a longer tf - t0 or a shorter control_period")


def _gain_spec(g: Any) -> GainSpec:
    if g is None:
        return GainSpec("constant", DEFAULT_ALPHA, None, None, DEFAULT_ALPHA0, DEFAULT_DELTA)
    return GainSpec(g.type, getattr(g, "alpha", None), getattr(g, "t0", None), getattr(g, "tf", None),
                    getattr(g, "alpha0", DEFAULT_ALPHA0), getattr(g, "delta", DEFAULT_DELTA))


def _limits_spec(top: Any, own: Any) -> LimitsSpec | None:
    """The limits of a robot: the top-level section's keys, overridden by the robot's own."""
    if top is None and own is None:
        return None
    values: dict[str, Any] = {}
    for section in (top, own):
        if section is not None:
            values.update({k: getattr(section, k) for k in section.model_fields_set})
    return LimitsSpec(**{k: v for k, v in values.items() if v is not None or k.startswith("max_")})


def _robot_spec(m: Any, top_limits: Any = None) -> RobotSpec:
    pose = tuple(m.pose)
    theta = pose[2] if len(pose) == 3 else 0.0
    values: dict[str, Any] = {"axle_length": None, "wheel_diameter": None, "max_wheel_speed": None, "radius": 0.0}
    preset = getattr(m, "preset", None)
    if preset is not None:
        values.update({k: v for k, v in _PRESET_REGISTRY[preset].meta.items() if k in values})
    fields = m.model_fields_set
    for k in values:
        if k in fields:
            values[k] = getattr(m, k)
    lookahead = getattr(m, "lookahead", 0.0)
    return RobotSpec(m.name, m.model, (pose[0], pose[1], theta), lookahead, values["axle_length"],
                     values["wheel_diameter"], values["max_wheel_speed"], getattr(m, "wheel_time_constant", 0.0),
                     preset, float(values["radius"] or 0.0), _limits_spec(top_limits, getattr(m, "limits", None)))


def _obstacle_spec(m: Any) -> ObstacleSpec:
    position = (m.position[0], m.position[1])
    if m.motion == "velocity":
        return ObstacleSpec(m.name, position, m.safety_distance, "velocity", tuple(m.velocity))
    if m.motion == "waypoints":
        points, times = m.timing()
        return ObstacleSpec(m.name, position, m.safety_distance, "waypoints", None, points, times)
    return ObstacleSpec(m.name, position, m.safety_distance)


@dataclass
class _Context:
    root: Node
    robots: tuple[str, ...]
    obstacles: dict[str, ObstacleSpec]
    control_period: float
    warn: _Warnings
    yield_at: dict[str, tuple[Any, ...]] = field(default_factory=dict)

    def fail(self, loc: Sequence[Any], message: str) -> NoReturn:
        _fail_at(self.root, loc, message)

    def where(self, loc: Sequence[Any]) -> tuple[int | None, str | None]:
        return _where(self.root, (), loc)


def _task_robots(tm: Any, kind: Any, ctx: _Context, loc: tuple[Any, ...]) -> tuple[list[str], bool, bool]:
    """Robots of a task entry, whether they were ``all`` and whether they were given."""
    r = tm.robots
    valid = ", ".join(ctx.robots)
    if r is None:
        return list(ctx.robots), kind.robots == "group", False
    if r == ALL:
        return list(ctx.robots), True, True
    items = [r] if isinstance(r, str) else list(r)
    names: list[str] = []
    for j, name in enumerate(items):
        at = loc + ("robots",) + (() if isinstance(r, str) else (j,))
        if name not in ctx.robots:
            ctx.fail(at, f"unknown robot {name!r}{did_you_mean(name, ctx.robots + (ALL,))} (robots: {valid})")
        if name in names:
            ctx.fail(at, f"robot {name!r} is listed twice")
        names.append(name)
    return names, False, True


def _activation(tm: Any, safety: float | None, ctx: _Context, loc: tuple[Any, ...]) -> ActivationSpec:
    if tm.trigger is not None:
        policy = POLICIES[tm.trigger.policy]
        assert safety is not None
        distance = tm.trigger.activation_distance
        if distance is None:
            distance = policy.meta["default_distance"](safety)
        elif policy.meta["strict"] and not distance > safety:
            ctx.fail(loc + ("trigger", "activation_distance"),
                     f"expected activation_distance > safety_distance = {_fmt(safety)} m for the {policy.name} "
                     f"policy, got {_fmt(distance)}")
        elif not distance >= safety:
            ctx.fail(loc + ("trigger", "activation_distance"),
                     f"expected activation_distance >= safety_distance = {_fmt(safety)} m, got {_fmt(distance)}")
        return ActivationSpec("trigger", None, None, policy.name, distance)
    if tm.active is not None:
        return ActivationSpec("window", tm.active.start, tm.active.end, None, None)
    return ActivationSpec()


def _tasks_of(tm: Any, ctx: _Context, loc: tuple[Any, ...]) -> list[TaskSpec]:
    """Check one task entry against the rest of the file and expand it."""
    kind = TASK_KINDS[tm.kind]
    robots, as_all, given = _task_robots(tm, kind, ctx, loc)
    tctx = TaskContext(ctx.robots, ctx.obstacles, robots, given, as_all,
                       lambda keys, message: ctx.fail(loc + tuple(keys), message))
    resolved = kind.resolve(tm, tctx) if kind.resolve is not None else _generic_params(tm, kind)
    if resolved.robots is not None:
        robots, as_all = resolved.robots, False
    if len(robots) < kind.min_robots and kind.robots == "group":
        ctx.fail(loc + ("robots",), f"{_a(kind.name)} {kind.name} task needs at least {kind.min_robots} robots, "
                 f"got {len(robots)}")
    gain = _gain_spec(tm.gain)
    if gain.type == "tbg" and gain.tf is not None and gain.t0 is not None and \
            gain.tf - gain.t0 < ctx.control_period:
        ctx.fail(loc + ("gain", "tf"), f"expected tf - t0 >= control_period = {_fmt(ctx.control_period)} s (a gain "
                 f"converges over at least one control tick), got tf - t0 = {_fmt(gain.tf - gain.t0)} s")
    if tm.rejoin_time is not None and tm.rejoin_time < ctx.control_period:
        ctx.fail(loc + ("rejoin_time",), f"expected rejoin_time >= control_period = {_fmt(ctx.control_period)} s "
                 f"(the gain after rejoining converges over at least one control tick), got "
                 f"{_fmt(tm.rejoin_time)} s")
    if (w := _tbg_warning(gain, ctx.control_period)) is not None:
        line, key = ctx.where(loc + ("gain",))
        ctx.warn.append((line, key or "", w))
    activation = _activation(tm, resolved.safety_distance, ctx, loc)
    # avoidance tasks are barriers unless they are given a trigger (docs/design.md#limits)
    barrier = None
    if tm.barrier is not None:
        barrier = tm.barrier.gamma
    elif kind.distance_task and tm.trigger is None:
        barrier = float(_core.DEFAULT_BARRIER_GAMMA)
    tr = tm.transition
    transition = TransitionSpec() if tr is None or tr.duration == 0.0 else TransitionSpec(tr.shape, tr.duration)
    yield_to = tuple(tm.yield_to)

    def make(task_name: str, members: Sequence[str], extra: dict[str, Any]) -> TaskSpec:
        if len(task_name) > facts.MAX_NAME_LENGTH:
            ctx.fail(loc + ("name",), f"expected a task name of at most {facts.MAX_NAME_LENGTH} characters once "
                     f"expanded, got {task_name[:40]!r}... ({len(task_name)} characters)")
        if yield_to:
            ctx.yield_at[task_name] = loc + ("yield_to",)
        return TaskSpec(task_name, kind.name, tuple(members), tm.level, {**resolved.params, **extra}, gain,
                        activation, transition, tm.damping, yield_to, tm.rejoin_time, barrier)

    name = tm.name
    if kind.robots == "one":
        expand = as_all or len(robots) > 1
        return [make(f"{name}_{r}" if expand else name, (r,), resolved.per_robot.get(r, {})) for r in robots]
    if kind.robots == "pair":
        if not as_all and len(robots) == 2:
            return [make(name, robots, {})]
        return [make(f"{name}_{a}_{b}", (a, b), {}) for i, a in enumerate(robots) for b in robots[i + 1:]]
    return [make(name, robots, {})]


def _generic_params(tm: Any, kind: Any) -> Any:
    """Params of a kind without a resolve hook: its own keys as validated."""
    from .registry import Resolved
    return Resolved({k: getattr(tm, k) for k in kind.model.keys() if getattr(tm, k) is not None})


def _levels(doc: Any, tasks: Sequence[TaskSpec], ctx: _Context, skip_unused: bool) -> tuple[LevelSpec, ...]:
    damping: dict[int, float] = {}
    for task in tasks:
        damping[task.level] = max(damping.get(task.level, 0.0), task.damping)
    used = ", ".join(str(k) for k in sorted(damping))
    for k, lv in (doc.levels or {}).items():
        if k not in damping:
            if skip_unused:
                continue
            ctx.fail(("levels", k), f"level {k} has no tasks (levels used: {used})")
        if "damping" in lv.model_fields_set:
            damping[k] = lv.damping
    return tuple(LevelSpec(k, damping[k]) for k in sorted(damping))


def _events(doc: Any, tasks: list[TaskSpec], levels: Sequence[LevelSpec], ctx: _Context,
            seen: dict[str, int]) -> tuple[EventSpec, ...]:
    """Check the events in time order against the stack as the earlier events leave it.

    The stack is followed as the controller edits it: a swap moves the higher task
    just below the other one (on a new level), a level left empty disappears, an
    insertion goes on a level named by its number in the file (a level of the
    scenario that still exists) or on a new lowest level (a number larger than every
    level). Levels are ``[label, names]``; a level a swap creates has no label.
    """
    if not doc.events:
        return ()
    order = sorted(range(len(doc.events)), key=lambda i: doc.events[i].at)
    stack: list[list[Any]] = [[lv.level, [t.name for t in tasks if t.level == lv.level]] for lv in levels]
    present = {t.name for t in tasks}
    out: list[EventSpec] = []
    duration = doc.simulation.duration

    def level_of(name: str) -> int:
        return next(i for i, (_, names) in enumerate(stack) if name in names)

    def prune() -> None:
        stack[:] = [lv for lv in stack if lv[1]]

    for i in order:
        ev = doc.events[i]
        loc: tuple[Any, ...] = ("events", i)
        if ev.at > duration:
            ctx.fail(loc + ("at",), f"expected at <= duration = {_fmt(duration)} s, got {_fmt(ev.at)}")

        def known(name: str, at: tuple[Any, ...]) -> str:
            if name not in present:
                ctx.fail(at, f"no task {name!r} at t = {_fmt(ev.at)} s{did_you_mean(name, present)} "
                         f"(tasks then: {', '.join(sorted(present)) or 'none'})")
            return name

        if ev.edit == "swap":
            a, b = (known(n, loc + ("swap", j)) for j, n in enumerate(ev.swap))
            la, lb = level_of(a), level_of(b)
            if la == lb:
                ctx.fail(loc + ("swap",), f"tasks {a!r} and {b!r} are on the same level then: a swap exchanges the "
                         "priorities of tasks on different levels")
            hi, lo = (a, b) if la < lb else (b, a)
            old = stack[min(la, lb)]
            old[1].remove(hi)
            new_label = old[0] if not old[1] else None
            stack.insert(max(la, lb) + 1, [new_label, [hi]])
            if not old[1]:
                old[0] = None
            prune()
            out.append(EventSpec(ev.at, "swap", (a, b), (), ev.duration, ev.shape))
        elif ev.edit == "remove":
            name = known(ev.remove, loc + ("remove",))
            stack[level_of(name)][1].remove(name)
            present.discard(name)
            prune()
            out.append(EventSpec(ev.at, "remove", (name,), (), ev.duration, ev.shape))
        else:
            new = _tasks_of(ev.insert, ctx, loc + ("insert",))
            if len(new) != 1:
                ctx.fail(loc + ("insert", "robots"), f"an inserted entry must be one task, this one expands to "
                         f"{len(new)} ({', '.join(t.name for t in new)}); give one event per task")
            labels = [lv[0] for lv in stack if lv[0] is not None]
            level = new[0].level
            for t in new:
                if t.name in present or t.name in seen:
                    ctx.fail(loc + ("insert", "name"), f"task {t.name!r} already exists; an inserted task needs "
                             "a name of its own")
                if t.activation.mode != "always" or t.yield_to:
                    ctx.fail(loc + ("insert",), "an inserted task is active from its insertion on (no 'active', "
                             "'trigger' or 'yield_to'); its ramp is the event's duration")
            if level in labels:
                target = next(lv for lv in stack if lv[0] == level)
                anchor = tuple(target[1])
            elif level == max(labels, default=0) + 1:
                target = [level, []]
                stack.append(target)
                anchor = ()
            else:
                ctx.fail(loc + ("insert", "level"), f"expected a level the stack has at t = {_fmt(ev.at)} s "
                         f"({', '.join(map(str, labels)) or 'none'}) or {max(labels, default=0) + 1} for a new "
                         f"lowest level, got {level}")
            for t in new:
                target[1].append(t.name)
                present.add(t.name)
                seen[t.name] = 0
            out.append(EventSpec(ev.at, "insert", (), tuple(new), ev.duration, ev.shape, anchor))
    return tuple(out)


def _build(root: Node | None, default_name: str, source: str | None, warn: _Warnings) -> Scenario:
    """The scenario of a whole document, its variants included."""
    base = _build_one(root, default_name, source, warn)
    assert root is not None
    if (node := root.get("variants")) is None:
        return base
    return dataclasses.replace(base, variants=_parse_variants(node, root, base, source, warn))


def _build_one(root: Node | None, default_name: str, source: str | None, warn: _Warnings, *,
               name_override: str | None = None, description_override: str | None = None,
               drop: Sequence[tuple[str, Node]] = ()) -> Scenario:
    """One scenario (variants ignored).

    For a variant, ``root`` is the merged document, the name and description
    are given and ``drop`` lists expanded task names to leave out, each with
    the ``remove_tasks`` item that asked for it.
    """
    if root is None:
        fail(1, None, "the file is empty; expected a mapping with keys robots, tasks, simulation")
    doc = _validate(root)
    name = doc.name if doc.name is not None else default_name
    description = doc.description.strip()
    if name_override is not None:
        name = name_override
    if description_override is not None:
        description = description_override

    s = doc.simulation
    simulation = SimulationSpec(s.duration, s.dt, s.dt if s.control_period is None else s.control_period,
                                s.integrator, s.seed, s.transition_cap)

    def unique(items: Sequence[Any], what: str, section: str) -> None:
        seen: dict[str, int | None] = {}
        for i, item in enumerate(items):
            line, key = _where(root, (section, i, "name"))
            if item.name in seen:
                fail(line, key, f"duplicate {what} name {item.name!r} (first defined on line {seen[item.name]})")
            seen[item.name] = line

    unique(doc.robots, "robot", "robots")
    robots = tuple(_robot_spec(r, doc.limits) for r in doc.robots)
    unique(doc.obstacles or (), "obstacle", "obstacles")
    obstacles = tuple(_obstacle_spec(o) for o in doc.obstacles or ())

    ctx = _Context(root, tuple(r.name for r in robots), {o.name: o for o in obstacles},
                   simulation.control_period, warn)
    tasks: list[TaskSpec] = []
    task_lines: dict[str, int | None] = {}
    for i, tm in enumerate(doc.tasks):
        for task in _tasks_of(tm, ctx, ("tasks", i)):
            line, key = _where(root, ("tasks", i, "name"))
            if task.name in task_lines:
                fail(line, key, f"duplicate task name {task.name!r} (first defined on line {task_lines[task.name]}; "
                     "multi-robot tasks expand to name_robot)")
            task_lines[task.name] = line
            tasks.append(task)

    if drop:
        names = [t.name for t in tasks]
        for dropped, dnode in drop:
            if dropped not in names:
                fail(dnode, dnode.key, f"task {dropped!r} does not exist once the variant's other changes are "
                     f"applied (tasks: {', '.join(names)})")
        gone = {d for d, _ in drop}
        tasks = [t for t in tasks if t.name not in gone]
        if not tasks:
            dnode = drop[-1][1]
            fail(dnode, dnode.key, "a variant must keep at least one task; this one removes them all")

    triggers = [t.name for t in tasks if t.activation.mode == "trigger"]
    for task in tasks:
        for target in task.yield_to:
            if target not in triggers:
                what = "is not a state-triggered task" if target in task_lines else "is not a task of the scenario"
                ctx.fail(ctx.yield_at[task.name],
                         f"task {task.name!r} gives way to {target!r}, which {what}; expected one of the triggered "
                         f"tasks ({', '.join(triggers) or 'none'}){did_you_mean(target, triggers)}")

    levels = _levels(doc, tasks, ctx, skip_unused=name_override is not None)
    events = _events(doc, tasks, levels, ctx, dict.fromkeys(task_lines, 0))
    return Scenario(name, description, source, robots, obstacles, tuple(tasks), simulation, levels, events=events)


# --------------------------------------------------------------------------
# Variants
# --------------------------------------------------------------------------


def _mapping(node: Node, what: str) -> Node:
    if node.kind != "map":
        fail(node, node.key, f"expected {what} (a mapping of keys to values), got {describe(to_plain(node))}")
    return node


def _sequence(node: Node, what: str) -> list[Node]:
    if node.kind != "seq":
        fail(node, node.key, f"expected {what} (a list), got {describe(to_plain(node))}")
    return node.value


def _string(node: Node, what: str = "a non-empty string") -> str:
    v = node.value
    if node.kind != "scalar" or not isinstance(v, str) or not v.strip():
        fail(node, node.key, f"expected {what}, got {describe(to_plain(node))}")
    return v


def _description(node: Node) -> str:
    if node.kind != "scalar" or not isinstance(node.value, str):
        fail(node, node.key, f"expected a string (description), got {describe(to_plain(node))}")
    return node.value.strip()


def _check_keys(node: Node, allowed: Sequence[str], required: Sequence[str] = (), *, what: str) -> None:
    for k in node.value:
        if k in allowed:
            continue
        shown = repr(k) if isinstance(k, str) else f"{k!r} (a {type(k).__name__})"
        fail(node.key_lines[k], node.child_key(k), f"unknown key {shown} in {what}{did_you_mean(k, allowed)} "
             f"(valid keys: {', '.join(allowed)})")
    for k in required:
        if k not in node.value:
            fail(node, node.child_key(k), f"missing required key {k!r} in {what}")


def _is_null(node: Node) -> bool:
    return node.kind == "scalar" and node.value is None


def _merge_nodes(base: Node, patch: Node) -> Node | None:
    """Deep merge of a variant's ``patch`` into ``base`` (None: key removed).

    Mappings merge key by key; any other value replaces the base value (lists
    are replaced whole); ``null`` removes the key. Every value keeps the key
    and line of where it was written; a merged mapping takes the variant's.
    """
    if _is_null(patch):
        return None
    if base.kind != "map" or patch.kind != "map":
        return patch
    value, lines = dict(base.value), dict(base.key_lines)
    removed = dict(base.removed)
    for k, child in patch.value.items():
        if k not in value and _is_null(child):
            removed[k] = patch.key_lines[k]  # checked by the schema: a misspelt key is an error
            continue
        merged = _merge_nodes(value[k], child) if k in value else child
        if merged is None:
            value.pop(k, None)
            lines.pop(k, None)
        else:
            value[k] = merged
            lines[k] = patch.key_lines[k]
    return Node("map", value, patch.line, patch.key, lines, removed)


def _variant_name(node: Node, seen: dict[str, int]) -> str:
    name = _string(node, "a non-empty string (variant name)")
    if not _VARIANT_NAME.match(name):
        fail(node, node.key, "expected a variant name usable as a directory name (letters, digits, '_', '-' "
              f"and '.', starting with a letter or digit, at most 64 characters), got {name!r}")
    if name == BASE_RUN:
        fail(node, node.key, f"{BASE_RUN!r} is reserved: it names the scenario without changes; choose "
              "another variant name")
    if name.lower().endswith(_FILE_SUFFIXES):
        fail(node, node.key, f"variant name {name!r} looks like a file name (its results are written to a "
              "directory of that name next to the figures); choose another name")
    if name in seen:
        fail(node, node.key, f"duplicate variant name {name!r} (first defined on line {seen[name]})")
    seen[name] = node.line
    return name


def _parse_variants(node: Node, root: Node, base: Scenario, source: str | None,
                    warn: _Warnings) -> tuple[tuple[str, str, Scenario], ...]:
    """Validate ``variants`` and build each variant's scenario."""
    items = _sequence(node, "the list of variants")
    base_warnings = set(warn)
    seen: dict[str, int] = {}
    out = []
    for i, item in enumerate(items):
        out.append(_parse_variant(i, item, root, base, source, seen, base_warnings, warn))
    return tuple(out)


def _parse_variant(i: int, item: Node, root: Node, base: Scenario, source: str | None,
                   seen: dict[str, int], base_warnings: set, warn: _Warnings) -> tuple[str, str, Scenario]:
    _mapping(item, "a variant {name, description, remove_tasks, tasks, simulation, obstacles}")
    _check_keys(item, tuple(Variant.keys()), ("name",), what="a variant")
    vname = _variant_name(item.value["name"], seen)
    own = f"variants[{i}]"
    try:
        return _variant_scenario(item, vname, root, base, source, base_warnings, warn)
    except Invalid as exc:
        key = exc.key or ""
        where = "" if key == own or key.startswith((own + ".", own + "[")) else f" ({own})"
        raise Invalid(f"in variant {vname!r}{where}: {exc.message}", exc.line, exc.key) from None


def _variant_scenario(item: Node, vname: str, root: Node, base: Scenario, source: str | None,
                      base_warnings: set, warn: _Warnings) -> tuple[str, str, Scenario]:
    """Apply variant ``item`` to the base document and build its scenario."""
    description = "" if (n := item.get("description")) is None else _description(n)

    # The base document was validated: every task entry and obstacle has a string name.
    tasks_node = root.value["tasks"]
    entries: list[Node] = tasks_node.value
    written = [e.value["name"].value for e in entries]
    expanded = [t.name for t in base.tasks]
    entry_of = {}  # expanded name -> written name of its entry, for messages
    for w in written:
        for t in expanded:
            if t == w or t.startswith(f"{w}_"):
                entry_of.setdefault(t, w)
    known = list(dict.fromkeys(written + expanded))

    def unknown_task(tname: Any, where: Node | int, key: str, pool: Sequence[str]) -> NoReturn:
        fail(where, key, f"unknown task {tname!r}{did_you_mean(tname, pool)} "
              f"(tasks: {', '.join(dict.fromkeys(pool))})")

    removed_entries: set[str] = set()
    drop: list[tuple[str, Node]] = []
    if (n := item.get("remove_tasks")) is not None:
        listed: set[str] = set()
        for r in _sequence(n, "task names to remove"):
            tname = _string(r, "a task name")
            if tname in listed:
                fail(r, r.key, f"task {tname!r} is listed twice")
            listed.add(tname)
            if tname in written:
                removed_entries.add(tname)
            elif tname in expanded:
                drop.append((tname, r))
            else:
                unknown_task(tname, r, r.key, known)

    patches: dict[str, Node] = {}
    if (n := item.get("tasks")) is not None:
        _mapping(n, "task changes {task name: {key: value, ...}}")
        for tname, pnode in n.value.items():
            kline, tkey = n.key_lines[tname], n.child_key(tname)
            if tname not in written:
                if tname in expanded:
                    entry = entry_of.get(tname)
                    whole = f"change the entry {entry!r}" if entry else "change the entry as written in 'tasks'"
                    fail(kline, tkey, f"task {tname!r} comes from expanding a multi-robot entry; a variant "
                          f"changes whole entries: {whole} (or use remove_tasks: [{tname}] to drop only it)")
                unknown_task(tname, kline, tkey, written)
            if tname in removed_entries:
                fail(kline, tkey, f"task {tname!r} is removed by this variant's remove_tasks; it cannot also "
                      "be changed")
            _mapping(pnode, f"changes to task {tname!r}")
            patches[tname] = pnode

    obstacles_node = root.get("obstacles")
    obstacle_patches: dict[str, Node] = {}
    if (n := item.get("obstacles")) is not None:
        _mapping(n, "obstacle changes {obstacle name: {key: value, ...}}")
        onames = [o.value["name"].value for o in obstacles_node.value] if obstacles_node is not None else []
        for oname, pnode in n.value.items():
            kline, okey = n.key_lines[oname], n.child_key(oname)
            if oname not in onames:
                if not onames:
                    fail(kline, okey, f"unknown obstacle {oname!r}: the scenario defines no obstacles")
                fail(kline, okey, f"unknown obstacle {oname!r}{did_you_mean(oname, onames)} "
                      f"(obstacles: {', '.join(onames)})")
            _mapping(pnode, f"changes to obstacle {oname!r}")
            obstacle_patches[oname] = pnode

    value, lines = dict(root.value), dict(root.key_lines)
    value.pop("variants", None)
    new_entries = []
    for entry, w in zip(entries, written):
        if w in removed_entries:
            continue
        merged = _merge_nodes(entry, patches[w]) if w in patches else entry
        assert merged is not None
        new_entries.append(merged)
    if not new_entries:
        rnode = item.value["remove_tasks"]
        fail(rnode, rnode.key, "a variant must keep at least one task; this one removes them all")
    value["tasks"] = Node("seq", new_entries, tasks_node.line, tasks_node.key)
    if obstacle_patches:
        assert obstacles_node is not None
        obstacles = []
        for o in obstacles_node.value:
            p = obstacle_patches.get(o.value["name"].value)
            merged = o if p is None else _merge_nodes(o, p)
            assert merged is not None
            obstacles.append(merged)
        value["obstacles"] = Node("seq", obstacles, obstacles_node.line, obstacles_node.key)
    if (n := item.get("simulation")) is not None:
        _mapping(n, "changes to the simulation settings")
        merged = _merge_nodes(root.value["simulation"], n)
        assert merged is not None
        value["simulation"], lines["simulation"] = merged, item.key_lines["simulation"]
    vroot = Node("map", value, root.line, root.key, lines)

    vwarn: _Warnings = []
    scenario = _build_one(vroot, base.name, source, vwarn, name_override=f"{base.name}/{vname}",
                          description_override=description or base.description, drop=drop)
    for w in vwarn:
        if w not in base_warnings:
            warn.append((w[0], w[1], f"in variant {vname!r}: {w[2]}"))
    return (vname, description, scenario)


# --------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------


def _scenario_dir() -> Any:
    """The bundled scenarios directory (an importlib.resources Traversable)."""
    return resources.files("teamstack.scenario").joinpath("bundled")


def _bundled_names() -> list[str]:
    try:
        return sorted(p.name[: -len(".yaml")] for p in _scenario_dir().iterdir()
                      if p.name.endswith(".yaml") and p.is_file())
    except (FileNotFoundError, NotADirectoryError):
        return []


def _emit(warn: list[tuple[int | None, str, str]], label: str) -> None:
    for line, key, message in warn:
        where = label + (f":{line}" if line is not None else "")
        warnings.warn(f"{where}: {key}: {message}", ScenarioWarning, stacklevel=4)


def parse_scenario(text: str, *, source: str | None = None, name: str | None = None) -> Scenario:
    """Parse and validate scenario YAML ``text``.

    Parameters
    ----------
    text
        The YAML document.
    source
        Where the text comes from (used in error messages and stored in
        :attr:`Scenario.source`); ``None`` for in-memory text.
    name
        Default scenario name when the document has no ``name`` key
        (default: the stem of ``source``, else ``"scenario"``).

    Raises
    ------
    ScenarioError
        On any problem with the document.
    """
    label = source if source is not None else "<string>"
    default = name or (Path(source).stem if source else "scenario")
    warn: list[tuple[int | None, str, str]] = []
    try:
        scenario = _build(compose(text), default, source, warn)
    except Invalid as exc:
        raise ScenarioError(exc.message, path=label, line=exc.line, key=exc.key) from None
    _emit(warn, label)
    return scenario


def parse_dict(data: Mapping[str, Any], *, source: str | None = None, name: str | None = None,
               label: str | None = None) -> Scenario:
    """Validate a scenario given as plain data (as :meth:`Scenario.to_dict` returns it).

    Errors name ``label`` (default: ``source`` or ``<dict>``) and the dotted
    key; there are no line numbers.
    """
    where = label or source or "<dict>"
    warn: list[tuple[int | None, str, str]] = []
    try:
        root = _from_plain(copy.deepcopy(dict(data)) if isinstance(data, Mapping) else data, "")
        scenario = _build(root, name or (Path(source).stem if source else "scenario"), source, warn)
    except Invalid as exc:
        raise ScenarioError(exc.message, path=where, line=exc.line, key=exc.key) from None
    _emit(warn, where)
    return scenario


def _from_plain(value: Any, key: str) -> Node:
    """A node tree (without lines) for plain data."""
    if isinstance(value, dict):
        children = {k: _from_plain(v, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
        return Node("map", children, None, key, {k: None for k in value})  # type: ignore[arg-type]
    if isinstance(value, (list, tuple)):
        return Node("seq", [_from_plain(v, f"{key}[{i}]") for i, v in enumerate(value)], None, key)  # type: ignore[arg-type]
    return Node("scalar", value, None, key)  # type: ignore[arg-type]


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError("no such file", path=path) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, expected a scenario file (.yaml)", path=path) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})", path=path) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read the file: {exc.strerror or exc}", path=path) from None


def load_scenario(path_or_name: str | os.PathLike[str]) -> Scenario:
    """Load and validate a scenario file or a bundled scenario.

    ``path_or_name`` is a path to a YAML file, or the name of a bundled
    scenario (``load_scenario("exp1")``, see :func:`list_scenarios`). A plain
    name without a directory or ``.yaml``/``.yml`` suffix that is not an
    existing file is looked up among the bundled scenarios.

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable or invalid.
    ScenarioWarning
        (a warning, not an exception) for valid but questionable settings.
    """
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ScenarioError(f"expected a file path or a bundled scenario name, got {path_or_name!r}")
    text_name = os.fspath(path_or_name)
    path = Path(text_name)
    is_plain_name = (isinstance(path_or_name, str) and os.sep not in text_name and "/" not in text_name
                     and path.suffix not in (".yaml", ".yml") and text_name not in ("", ".", ".."))
    if is_plain_name and not path.exists():
        bundled = _bundled_names()
        if text_name not in bundled:
            listed = ", ".join(bundled) if bundled else "none"
            raise ScenarioError(
                f"no such file, and no bundled scenario of that name{did_you_mean(text_name, bundled)} "
                f"(bundled scenarios: {listed})", path=text_name)
        resource = _scenario_dir().joinpath(f"{text_name}.yaml")
        return parse_scenario(resource.read_text(encoding="utf-8"), source=str(resource), name=text_name)
    return parse_scenario(_read(path), source=str(path), name=path.stem)


def validate_file(path: str | os.PathLike[str]) -> Scenario:
    """Validate a scenario file (as :func:`load_scenario`) and return it.

    Used by ``teamstack validate``; raises :class:`ScenarioError` on the first
    problem found.
    """
    return load_scenario(path)


def list_scenarios() -> list[tuple[str, str]]:
    """``(name, description)`` of every bundled scenario, sorted by name.

    The description is read without full validation; a bundled file that
    cannot be parsed is listed with an empty description.
    """
    out: list[tuple[str, str]] = []
    for name in _bundled_names():
        description = ""
        try:
            data = yaml.load(_scenario_dir().joinpath(f"{name}.yaml").read_text(encoding="utf-8"),
                             Loader=Loader)
        except (yaml.YAMLError, OSError, UnicodeDecodeError):
            data = None
        if isinstance(data, dict) and isinstance(data.get("description"), str):
            description = " ".join(data["description"].split())
        out.append((name, description))
    return out
