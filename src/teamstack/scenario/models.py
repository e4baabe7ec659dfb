"""The pydantic models of the scenario format, and the built-in task kinds.

Sections (robots, obstacles, gains, activation, transitions, simulation,
levels, events) are :class:`~teamstack.scenario.schema.Section` models; the
models of task kinds, gain types and robot models are the entries of their
registries (:mod:`teamstack.scenario.registry`), and :func:`document_model`
assembles the whole format from the registries as they are now (rebuilt
after a registration).

To add a key to a section, add one annotated field to its class here (type
from :mod:`~teamstack.scenario.schema`, with its unit and description) and
read it where the section is turned into its spec (``validate.py``); the
validator, the JSON Schema and the key reference of ``docs/scenarios.md``
follow. A key of one task kind goes in that kind's model.
"""



import math
from functools import lru_cache
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BeforeValidator, Field, WithJsonSchema, create_model, model_validator

from .. import _core
from . import facts
from .registry import (GAINS, INTEGRATORS, POLICIES, PRESETS, ROBOT_MODELS, SHAPES, TASK_KINDS, Entry, Resolved,
                       TaskContext, TaskKind, register_task_kind, registry_version)
from .schema import name as Name
from .schema import (Omittable, Section, a, choice, error, fmt, integer, mapping_of, number, one_or_list, point,
                     sequence, text, validated_by, vector)
from .yamltree import describe, did_you_mean

ALL = "all"

# --------------------------------------------------------------------------
# Gains
# --------------------------------------------------------------------------


class _Gain(Section):
    expect = "a gain"

    @classmethod
    def elsewhere(cls) -> dict[str, str]:
        own = cls.keys()
        gtype = cls.gain_type()
        out: dict[str, str] = {}
        for entry in GAINS:
            if entry.name == gtype or entry.model is None:
                continue
            for k in entry.model.keys():
                if k not in own:
                    out.setdefault(k, f"{k!r} is not a parameter of a {gtype} gain ({gtype} takes: "
                                      f"{', '.join(own[1:])}; {k!r} belongs to a {entry.name} gain)")
        return out

    @classmethod
    def gain_type(cls) -> str:
        return cls.model_fields["type"].annotation.__args__[0]  # type: ignore[union-attr]


class ConstantGain(_Gain):
    """Constant gain: e_dot* = -alpha e."""

    what = "a constant gain"
    type: Literal["constant"]
    alpha: Annotated[float, number("convergence rate", gt=0.0, unit="1/s")] = facts.DEFAULT_ALPHA


class TbgGain(_Gain):
    """Time base generator gain converging at tf (docs/design.md#gains)."""

    what = "a tbg gain"
    type: Literal["tbg"]
    t0: Annotated[float, number("start of the convergence window", unit="s")] = 0.0
    tf: Annotated[float, number("convergence time", unit="s")]
    alpha0: Annotated[float, number("constant part of the gain", ge=0.0, unit="1/s")] = facts.DEFAULT_ALPHA0
    delta: Annotated[float, number("residual parameter: e(tf) = delta/(1+delta) e(t0)", gt=0.0)] = facts.DEFAULT_DELTA

    @model_validator(mode="after")
    def _window(self) -> "TbgGain":
        if not self.tf > self.t0:
            raise error(f"expected tf > t0 = {fmt(self.t0)} s, got {fmt(self.tf)}", "tf")
        return self


def tagged(registry: Any, tag: str, what: str, missing_hint: str = "") -> Any:
    """A union of the models of ``registry``'s entries, told apart by the key ``tag``."""
    models = [e.model for e in registry if e.model is not None]

    def check(v: Any) -> Any:
        if not isinstance(v, dict):
            raise error(f"expected {what} (a mapping of keys to values), got {describe(v)}")
        if tag not in v:
            hint = missing_hint or f" (one of: {', '.join(registry.names())})"
            raise error(f"missing required key {tag!r} in {what}{hint}", tag)
        t = v[tag]
        pool = registry.names()
        if not isinstance(t, str):
            raise error(f"expected {a(registry.concept)} {registry.concept} (one of: {', '.join(pool)}), "
                        f"got {describe(t)}", tag)
        if t not in pool:
            raise error(f"unknown {registry.concept} {t!r}{did_you_mean(t, pool)} (valid: {', '.join(pool)})", tag)
        return v

    union = models[0] if len(models) == 1 else Annotated[Union[tuple(models)], Field(discriminator=tag)]
    return Annotated[union, BeforeValidator(check)]


# --------------------------------------------------------------------------
# Activation and transitions
# --------------------------------------------------------------------------


class Window(Section):
    """Active from start to end (either may be omitted or null: unbounded)."""

    what = "an activation window"
    expect = "an activation window {start, end}"
    start: Annotated[Optional[float], number("switch-on time", ge=0.0, unit="s", nullable=True)] = None
    end: Annotated[Optional[float], number("switch-off time", ge=0.0, unit="s", nullable=True)] = None

    @model_validator(mode="after")
    def _bounds(self) -> "Window":
        if self.start is None and self.end is None:
            raise error("expected at least one of 'start' and 'end' [s] (omit 'active' for an always active task)")
        if self.start is not None and self.end is not None and not self.end > self.start:
            raise error(f"expected end > start = {fmt(self.start)} s, got {fmt(self.end)}", "end")
        return self


class Trigger(Section):
    """State-based switching of a distance task (obstacle, pair avoidance)."""

    what = "a trigger"
    expect = "a trigger {policy, activation_distance}"
    policy: Annotated[str, choice(POLICIES.names, "activation policy", "when the task switches on")] = "early"
    activation_distance: Annotated[Omittable[float], number(
        "distance at which the task switches on (default: safety distance + "
        f"{facts.EARLY_MARGIN:g} m for early, the safety distance for paper)", gt=0.0, unit="m")] = None


class Transition(Section):
    """Shape and duration of a task's activation ramps."""

    what = "a transition"
    shape: Annotated[str, choice(SHAPES.names, "transition shape", "ramp shape")] = "cosine"
    duration: Annotated[float, number("ramp duration (0: abrupt)", ge=0.0, unit="s")] = 0.0

    @model_validator(mode="after")
    def _abrupt(self) -> "Transition":
        if self.shape == "abrupt" and self.duration > 0.0:
            raise error(f"an abrupt transition has no duration: expected 0 (or omit it), got {fmt(self.duration)}",
                        "duration")
        return self


# --------------------------------------------------------------------------
# Robots and obstacles
# --------------------------------------------------------------------------


def _robot_name(v: Any) -> Any:
    if v == ALL:
        raise error("'all' is reserved (tasks use `robots: all` for the whole team); choose another robot name")
    return v


RobotName = Annotated[str, Name("robot", "robot name (not 'all')"), BeforeValidator(_robot_name)]


def _flag(v: Any) -> Any:
    if not isinstance(v, bool):
        raise error(f"expected true or false, got {describe(v)}")
    return v


LIMIT_SHAPES = ("inscribed", "circumscribed", "box")


class Limits(Section):
    """Limits that no task can override: the top of the hierarchy (docs/design.md#limits).
    Given at the top level (every robot) and per robot (its keys override the top level's)."""

    what = "limits"
    expect = "limits {max_speed, max_acceleration, shape, sides, wheels}"
    max_speed: Annotated[Optional[float], number("speed limit of the controlled point (null: none)", gt=0.0,
                                                 unit="m/s", nullable=True)] = None
    max_acceleration: Annotated[Optional[float], number(
        "|q̇ − q̇_prev| <= max_acceleration · control period (null: none)", gt=0.0, unit="m/s^2", nullable=True)] = None
    shape: Annotated[Omittable[str], choice(
        lambda: LIMIT_SHAPES, "limit shape", "polygon inscribed in the speed disc (never above "
        "max_speed; default), circumscribed about it, or the exact box |x|, |y| <= max_speed")] = None
    sides: Annotated[Omittable[int], integer(
        "sides of the polygon (even; default " + str(int(_core.DEFAULT_LIMIT_SIDES)) + ")", ge=4, le=256)] = None
    wheels: Annotated[bool | None, BeforeValidator(_flag),
                      WithJsonSchema({"type": "boolean", "description": "exact wheel-speed rows of a unicycle "
                                      "from its max_wheel_speed (default true)"})] = None

    @model_validator(mode="after")
    def _even(self) -> "Limits":
        if self.sides is not None and self.sides % 2:
            raise error(f"expected an even number of polygon sides, got {self.sides}", "sides")
        return self


class Barrier(Section):
    """Barrier form of an avoidance task: the always-present inequality ė >= −gamma e."""

    what = "a barrier"
    expect = "a barrier {gamma}"
    gamma: Annotated[float, number("barrier rate: the distance may shrink at most at rate gamma e", gt=0.0,
                                   unit="1/s")] = float(_core.DEFAULT_BARRIER_GAMMA)


class _Robot(Section):
    what = "a robot"
    expect = "a robot"


BodyRadius = Annotated[float, number("the body is a disc of this radius about the axle centre (unicycle) or the robot "
                    "(single integrator); default: the preset's, else 0", ge=0.0, unit="m")]


class SingleIntegratorRobot(_Robot):
    """A robot that moves at the commanded velocity."""

    name: RobotName
    model: Literal["single_integrator"]
    pose: Annotated[tuple[float, ...], vector("pose", (2,), "position x, y", unit="m")]
    radius: Omittable[BodyRadius] = None
    limits: Omittable[Limits] = None

    @classmethod
    def elsewhere(cls) -> dict[str, str]:
        return {k: f"{k!r} applies only to unicycle robots; this robot's model is single_integrator"
                for k in UnicycleRobot.keys() if k not in cls.keys()}


class UnicycleRobot(_Robot):
    """A differential-drive robot controlled at the point `lookahead` ahead of its axle."""

    name: RobotName
    model: Literal["unicycle"]
    pose: Annotated[tuple[float, ...], vector("pose", (2, 3),
                                              "x, y [m] and heading theta [rad] (default 0) of the axle centre")]
    radius: Omittable[BodyRadius] = None
    limits: Omittable[Limits] = None
    preset: Annotated[Omittable[str], choice(PRESETS.names, "robot preset",
                                             "wheel geometry and speed limit of a known robot")] = None
    lookahead: Annotated[float, number("distance of the controlled point ahead of the axle", gt=0.0, unit="m")] = \
        facts.DEFAULT_LOOKAHEAD
    axle_length: Annotated[Omittable[float], number("distance between the wheels", gt=0.0, unit="m")] = None
    wheel_diameter: Annotated[Omittable[float], number("wheel diameter", gt=0.0, unit="m")] = None
    max_wheel_speed: Annotated[Optional[float], number("wheel speed limit (null: none)", gt=0.0, unit="m/s",
                                                       nullable=True)] = None
    wheel_time_constant: Annotated[float, number("first-order lag of the wheels (0: none)", ge=0.0, unit="s")] = 0.0

    @model_validator(mode="after")
    def _axle(self) -> "UnicycleRobot":
        if self.axle_length is None and self.preset is None:
            raise error("missing required key 'axle_length' in a unicycle robot without a preset "
                        f"(give axle_length [m] or preset: {' or '.join(PRESETS.names())})", "axle_length")
        return self


class Obstacle(Section):
    """A point obstacle, fixed or moving (velocity, or waypoints with speed or times)."""

    what = "an obstacle"
    name: Annotated[str, Name("obstacle", "obstacle name")]
    position: Annotated[tuple[float, ...], point("position [x, y]", "position at t = 0")]
    safety_distance: Annotated[float, number("distance robots keep from it", gt=0.0, unit="m")]
    velocity: Annotated[Omittable[tuple[float, ...]], point("velocity [vx, vy]", "constant velocity",
                                                            unit="m/s")] = None
    waypoints: Omittable[Annotated[list[Annotated[tuple[float, ...], point("a waypoint [x, y]")]],
                         BeforeValidator(sequence("waypoints [[x, y], ...]")),
                         Field(description="points visited after `position`, piecewise linearly [m]")]] = None
    speed: Annotated[Omittable[float], number("speed along the waypoints", gt=0.0, unit="m/s")] = None
    times: Omittable[Annotated[list[Annotated[float, number(unit="s")]],
                               BeforeValidator(sequence("times [t1, t2, ...]")),
                               Field(description="time of each waypoint [s]")]] = None

    @model_validator(mode="after")
    def _motion(self) -> "Obstacle":
        if self.velocity is not None and self.waypoints is not None:
            raise error("velocity and waypoints are mutually exclusive: give one motion", "waypoints")
        if self.waypoints is None:
            for k in ("speed", "times"):
                if getattr(self, k) is not None:
                    raise error(f"{k!r} needs 'waypoints'", k)
            return self
        self.timing()
        return self

    @property
    def motion(self) -> str:
        return "velocity" if self.velocity is not None else "waypoints" if self.waypoints is not None else "static"

    def timing(self) -> tuple[tuple[tuple[float, float], ...], tuple[float, ...]]:
        """All waypoints (``position`` first) and their times, checked."""
        assert self.waypoints is not None
        points = [(p[0], p[1]) for p in self.waypoints]
        if not points:
            raise error("expected at least one waypoint, got an empty list", "waypoints")
        if self.speed is not None and self.times is not None:
            raise error("speed and times are mutually exclusive: give one", "times")
        if self.speed is None and self.times is None:
            raise error("waypoints need either 'speed' [m/s] or 'times' [s] (one per waypoint)", "waypoints")
        times = [0.0]
        if self.speed is not None:
            prev = tuple(self.position)
            for i, p in enumerate(points):
                dist = math.hypot(p[0] - prev[0], p[1] - prev[1])
                if dist == 0.0:
                    raise error("waypoint repeats the previous point (the first waypoint follows 'position'); "
                                "with 'speed' consecutive points must differ", "waypoints", i)
                times.append(times[-1] + dist / self.speed)
                prev = p
            if not (math.isfinite(times[-1]) and times[-1] <= facts.MAX_MAGNITUDE):
                raise error(f"expected a speed giving finite waypoint times, got {fmt(self.speed)} m/s "
                            f"(the last waypoint would be reached at t = {fmt(times[-1])} s)", "speed")
        else:
            assert self.times is not None
            if len(self.times) != len(points):
                raise error(f"expected {len(points)} times (one per waypoint), got {describe(self.times)}", "times")
            for i, t in enumerate(self.times):
                if not t > times[-1]:
                    raise error("expected waypoint times > 0 (the obstacle is at 'position' at t = 0), got "
                                f"{fmt(t)}" if i == 0 else
                                f"expected strictly increasing times (> {fmt(times[-1])}), got {fmt(t)}", "times", i)
                times.append(t)
        # each segment's velocity must be finite (the core refuses it otherwise, without a line)
        every = [(self.position[0], self.position[1]), *points]
        for i in range(1, len(times)):
            dt = times[i] - times[i - 1]
            dx, dy = every[i][0] - every[i - 1][0], every[i][1] - every[i - 1][1]
            if not (dt > 0.0 and math.isfinite(dx / dt) and math.isfinite(dy / dt)):
                where = ("speed",) if self.speed is not None else ("times", i - 1)
                raise error(f"expected waypoint times that give a finite velocity, got {fmt(times[i - 1])} then "
                            f"{fmt(times[i])} s for {fmt(math.hypot(dx, dy))} m (from "
                            f"{'position' if i == 1 else f'waypoint {i - 2}'} to waypoint {i - 1})",
                            *where)
        return tuple(every), tuple(times)


# --------------------------------------------------------------------------
# Simulation and levels
# --------------------------------------------------------------------------

_MULTIPLE_RTOL = 1e-9


class Simulation(Section):
    """Simulation settings."""

    what = "simulation"
    expect = "the simulation settings"
    duration: Annotated[float, number("simulated time", gt=0.0, unit="s")]
    dt: Annotated[float, number("integration step", gt=0.0, unit="s")] = facts.DEFAULT_DT
    control_period: Annotated[Omittable[float], number(
        "time between control ticks, a multiple of dt (default: dt)", gt=0.0, unit="s")] = None
    integrator: Annotated[str, choice(INTEGRATORS.names, "integrator", "integration scheme")] = "rk4"
    seed: Annotated[int, integer("random seed", ge=0)] = 0
    transition_cap: Annotated[int, integer("most tasks in transition at once", ge=1, le=facts.MAX_TRANSITION_CAP,
                            hint=" (the core's limit on tasks in transition at once)")] = facts.DEFAULT_TRANSITION_CAP

    @model_validator(mode="after")
    def _periods(self) -> "Simulation":
        duration, dt = self.duration, self.dt
        if dt > duration:
            raise error(f"expected dt <= duration = {fmt(duration)} s, got {fmt(dt)}", "dt")
        cp = dt if self.control_period is None else self.control_period
        if self.control_period is not None:
            if cp < dt:
                raise error(f"expected control_period >= dt = {fmt(dt)} s, got {fmt(cp)}", "control_period")
            ratio = cp / dt
            if ratio > facts.MAX_STEPS:
                raise error(f"expected at most {facts.MAX_STEPS} integration steps per control period, got "
                            f"control_period / dt = {ratio:.6g} (control_period {fmt(cp)} s, dt {fmt(dt)} s)",
                            "control_period")
            steps = round(ratio)
            if abs(ratio - steps) > _MULTIPLE_RTOL * ratio:
                lo, hi = max(1, math.floor(ratio)), math.ceil(ratio)
                raise error(f"expected an integer multiple of dt = {fmt(dt)} s (the control is held "
                            f"between ticks), got {fmt(cp)} = {ratio:.6g} dt; use e.g. "
                            f"control_period {fmt(lo * dt)} or {fmt(hi * dt)}, or dt = control_period/{hi} "
                            f"= {cp / hi:.10g}", "control_period")
        ticks = duration / cp
        if ticks + 1 > facts.MAX_STEPS:
            raise error(f"expected at most {facts.MAX_STEPS} control ticks, got duration / control_period = "
                        f"{ticks:.6g} (duration {fmt(duration)} s, control_period {fmt(cp)} s)", "duration")
        return self


class Level(Section):
    """Settings of one priority level."""

    what = "a level"
    damping: Annotated[float, number("damping factor lambda of the level's solve", ge=0.0)] = 0.0


def _levels(v: Any) -> Any:
    if not isinstance(v, dict):
        raise error(f"expected levels {{level: {{damping: ...}}}} (a mapping of keys to values), got {describe(v)}")
    v = {int(k) if isinstance(k, str) and k.isdigit() else k: lv for k, lv in v.items()}  # JSON keys are strings
    for k, lv in v.items():
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise error(f"expected a level number (an integer >= 1; levels are numbered from 1) as key, got {k!r}", k)
        if not isinstance(lv, dict):
            raise error(f"expected the settings of level {k} (a mapping of keys to values), got {describe(lv)}", k)
        for key in lv:
            if key not in Level.keys():
                raise error(f"unknown key {key!r} in level {k}{did_you_mean(key, Level.keys())} "
                            f"(valid keys: {', '.join(Level.keys())})", k, key)
    return v


# --------------------------------------------------------------------------
# Tasks
# --------------------------------------------------------------------------


def _robots_ref(v: Any) -> Any:
    if v == ALL:
        return v
    if isinstance(v, str):
        return v
    if isinstance(v, list):
        if not v:
            raise error("expected at least one robot name, got an empty list")
        for i, item in enumerate(v):
            if not isinstance(item, str) or not item.strip():
                raise error(f"expected a robot name, got {describe(item)}", i)
        return v
    raise error(f"expected a robot name, a list of names or 'all', got {describe(v)}")


RobotsRef = Annotated[Union[str, list[str]], BeforeValidator(_robots_ref), WithJsonSchema({
    "description": "a robot name, a list of names, or 'all' (the whole team)",
    "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}, "minItems": 1}]})]

TaskName = Annotated[str, Name("task", "task name (entries on several robots expand to <name>_<robot>)")]


class TaskCommon(Section):
    """Keys every task takes."""

    expect = "a task"
    name: TaskName
    kind: str
    robots: Omittable[RobotsRef] = None
    level: Annotated[int, integer("priority level (1 = highest)", ge=1, hint=" (levels are numbered from 1)")]
    gain: Any = None
    active: Omittable[Window] = None
    trigger: Omittable[Trigger] = None
    transition: Omittable[Transition] = None
    damping: Annotated[float, number("damping factor lambda of the task's level (the level takes the largest)",
                                     ge=0.0)] = 0.0
    yield_to: Annotated[tuple[str, ...], one_or_list(
        "a task name", "triggered tasks this task gives way to while they are on",
        empty="expected at least one task name, got an empty list")] = ()
    rejoin_time: Annotated[Omittable[float], number(
        "after giving way, the task converges again within this time", gt=0.0, unit="s")] = None
    barrier: Omittable[Barrier] = None

    @classmethod
    def entry(cls) -> TaskKind:
        return TASK_KINDS[cls.model_fields["kind"].annotation.__args__[0]]  # type: ignore[union-attr]

    @classmethod
    def elsewhere(cls) -> dict[str, str]:
        kind = cls.entry()
        own = kind.model.keys() if kind.model is not None else []
        takes = ", ".join(own)
        out: dict[str, str] = {}
        for other in TASK_KINDS:
            for k in (other.model.keys() if other.model is not None else ()):
                if k not in own and k not in cls.keys():
                    out.setdefault(k, f"{k!r} is not a parameter of {a(kind.name)} {kind.name} task "
                                      f"({kind.name} takes: {takes})")
        return out

    @classmethod
    def required(cls, data: dict[Any, Any]) -> list[str]:
        out = ["name", "level"]
        kind = cls.entry()
        if kind.robots_required(data):
            out.append("robots")
        if kind.model is not None:
            out += [k for k in kind.model.required(data) if k not in out]
        return out

    @model_validator(mode="after")
    def _activation(self) -> "TaskCommon":
        kind = self.entry()
        if self.trigger is not None:
            if not kind.distance_task:
                takers = " and ".join(k.name for k in TASK_KINDS if k.distance_task)
                raise error(f"only {takers} tasks accept 'trigger'; this is {a(kind.name)} {kind.name} task "
                            "(use 'active: {start, end}' for a time window)", "trigger")
            if self.active is not None:
                raise error("give either 'active' (time window) or 'trigger', not both", "trigger")
        if self.barrier is not None:
            if not kind.distance_task:
                takers = " and ".join(k.name for k in TASK_KINDS if k.distance_task)
                raise error(f"only {takers} tasks have a barrier form; this is {a(kind.name)} {kind.name} task",
                            "barrier")
            if self.trigger is not None:
                raise error("give either 'barrier' (an always-present inequality) or 'trigger', not both",
                            "barrier")
        if self.yield_to and self.trigger is not None:
            raise error("a state-triggered task cannot itself give way to triggers (yield_to)", "yield_to")
        if self.rejoin_time is not None and not self.yield_to:
            raise error("rejoin_time needs yield_to (the triggers the task gives way to)", "rejoin_time")
        return self


def one_of(model: Any, first: str, second: str, what: str) -> None:
    """Exactly one of two keys of a kind's model."""
    x, y = getattr(model, first), getattr(model, second)
    if x is not None and y is not None:
        raise error(f"give either {first!r} or {second!r}, not both", second)
    if x is None and y is None:
        raise error(f"missing required key {first!r} (or {second!r}) in {what}", first)


# --- built-in kinds --------------------------------------------------------


class CircleParams(Section):
    center: Annotated[tuple[float, ...], point("center [x, y]", "centre of the circle")]
    radius: Annotated[float, number("radius of the circle", gt=0.0, unit="m")]


BETWEEN: tuple[str, ...] = ("bodies", "centres")
"""What avoidance distances measure: body to body (footprint discs; default) or
centre to centre (the paper's convention)."""

Between = Annotated[str, choice(lambda: BETWEEN, "avoidance distance ('between')",
                 "bodies: distances between the robots' footprint discs; centres: between controlled points")]


class ObstacleParams(Section):
    obstacle: Annotated[str, Name("obstacle", "name of the obstacle to avoid")]
    between: Between = "bodies"


class PairParams(Section):
    safety_distance: Annotated[float, number("distance the two robots keep", gt=0.0, unit="m")]
    between: Between = "bodies"


class GoalParams(Section):
    target: Annotated[Omittable[tuple[float, ...]], point("target [x, y]", "target of the robot")] = None
    targets: Omittable[Annotated[dict[str, Annotated[tuple[float, ...], point("target [x, y]")]],
                       BeforeValidator(mapping_of("targets {robot: [x, y], ...} (a mapping of keys to values)",
                                                  empty="expected at least one robot target, got an empty mapping")),
                       Field(description="a target per robot {robot: [x, y]} [m]")]] = None

    @model_validator(mode="after")
    def _one(self) -> "GoalParams":
        one_of(self, "target", "targets", "a goal task")
        return self


class MeanParams(Section):
    target: Annotated[tuple[float, ...], point("target [x, y]", "target of the robots' centroid")]


class VarianceParams(Section):
    target: Annotated[Omittable[tuple[float, ...]], vector("target [vx, vy]", (2,), "target variance of x and y",
                                                           ge=0.0, unit="m^2")] = None
    formation_radius: Annotated[Omittable[float], number("radius of the regular polygon the robots spread on",
                                                         gt=0.0, unit="m")] = None

    @model_validator(mode="after")
    def _one(self) -> "VarianceParams":
        one_of(self, "target", "formation_radius", "a variance task")
        return self


class AdjacentParams(Section):
    target: Annotated[Omittable[float], number("target sum of squared distances between neighbours / 2", ge=0.0,
                                               unit="m^2")] = None
    formation_radius: Annotated[Omittable[float], number("radius of the regular polygon the robots spread on",
                                                         gt=0.0, unit="m")] = None

    @model_validator(mode="after")
    def _one(self) -> "AdjacentParams":
        one_of(self, "target", "formation_radius", "an adjacent_distance task")
        return self


def _resolve_circle(p: CircleParams, ctx: TaskContext) -> Resolved:
    return Resolved({"center": p.center, "radius": p.radius})


def _resolve_obstacle(p: ObstacleParams, ctx: TaskContext) -> Resolved:
    if p.obstacle not in ctx.obstacles:
        if not ctx.obstacles:
            ctx.fail(("obstacle",), f"unknown obstacle {p.obstacle!r}: no obstacles are defined")
        ctx.fail(("obstacle",), f"unknown obstacle {p.obstacle!r}{did_you_mean(p.obstacle, ctx.obstacles)} "
                 f"(obstacles: {', '.join(ctx.obstacles)})")
    return Resolved({"obstacle": p.obstacle, "between": p.between},
                    safety_distance=ctx.obstacles[p.obstacle].safety_distance)


def _resolve_pair(p: PairParams, ctx: TaskContext) -> Resolved:
    if len(ctx.entry_robots) < 2:
        ctx.fail(("robots",), "a pair_avoidance task needs at least 2 robots (more, or 'all': every pair of them), "
                 f"got {len(ctx.entry_robots)}{' robot in the team' if ctx.as_all else ''}")
    return Resolved({"safety_distance": p.safety_distance, "between": p.between},
                    safety_distance=p.safety_distance)


def _resolve_goal(p: GoalParams, ctx: TaskContext) -> Resolved:
    if p.target is not None:
        if len(ctx.entry_robots) != 1:
            ctx.fail(("robots",), f"a goal task with 'target' takes one robot, got {len(ctx.entry_robots)}; for "
                     "several robots give 'targets: {robot: [x, y], ...}'")
        return Resolved({"target": p.target})
    assert p.targets is not None
    robots = ctx.entry_robots if ctx.robots_given else None
    for rname in p.targets:
        if rname not in ctx.robots:
            ctx.fail(("targets", rname), f"unknown robot {rname!r}{did_you_mean(rname, ctx.robots)} "
                     f"(robots: {', '.join(ctx.robots)})")
        if robots is not None and rname not in robots:
            ctx.fail(("targets", rname), f"robot {rname!r} is not in this task's robots ({', '.join(robots)})")
    for r in robots or ():
        if r not in p.targets:
            ctx.fail(("targets",), f"no target for robot {r!r} (robots: {', '.join(robots or ())})")
    per_robot = {r: {"target": tuple(t)} for r, t in p.targets.items()}
    return Resolved({}, per_robot=per_robot, robots=None if ctx.robots_given else list(p.targets))


def _need_two(ctx: TaskContext, what: str) -> None:
    if len(ctx.entry_robots) < 2:
        ctx.fail(("robots",), f"{what} needs at least 2 robots, got {len(ctx.entry_robots)}")


def _resolve_mean(p: MeanParams, ctx: TaskContext) -> Resolved:
    return Resolved({"target": p.target})


def _resolve_variance(p: VarianceParams, ctx: TaskContext) -> Resolved:
    _need_two(ctx, "a variance task")
    if p.target is not None:
        return Resolved({"target": tuple(p.target)})
    assert p.formation_radius is not None  # one of the two (VarianceParams)
    v = _core.regular_polygon_variance(p.formation_radius)
    return Resolved({"target": (float(v[0]), float(v[1]))})


def _resolve_adjacent(p: AdjacentParams, ctx: TaskContext) -> Resolved:
    _need_two(ctx, "an adjacent_distance task")
    if p.target is not None:
        return Resolved({"target": p.target})
    assert p.formation_radius is not None  # one of the two (AdjacentParams)
    return Resolved({"target": float(_core.regular_polygon_adjacent_distance(len(ctx.entry_robots),
                                                                          p.formation_radius))})


def _formation(task: Any) -> dict[str, Any]:
    vx = task.params.get("target")
    if vx is not None and abs(vx[0] - vx[1]) < 1e-12 and vx[0] > 0:
        return {"formation": {"radius": math.sqrt(2 * vx[0]), "n": len(task.robots)}}
    return {}


def builtin_task_kinds() -> list[TaskKind]:
    """The kinds of docs/design.md#tasks, in the order of the paper."""
    def footprint(spec: Any, scenario: Any, i: int) -> float:
        if spec.params.get("between", "bodies") != "bodies":
            return 0.0
        robot = scenario.robots[i]
        return float(ROBOT_MODELS[robot.model].make(robot).footprint_radius)

    def obstacle(spec: Any, scenario: Any, idx: list[int]) -> Any:
        ob = scenario.obstacle(spec.params["obstacle"])
        return _core.Obstacle(idx[0], ob.path(), ob.safety_distance, name=spec.name,
                              radius=footprint(spec, scenario, idx[0]))

    def pair(spec: Any, scenario: Any, idx: list[int]) -> Any:
        if len(idx) > 2:  # one task over every pair of its robots (validate._one_pair_set)
            return _core.PairAvoidanceSet(idx, spec.params["safety_distance"],
                                          [footprint(spec, scenario, i) for i in idx], name=spec.name)
        return _core.PairAvoidance(idx[0], idx[1], spec.params["safety_distance"], name=spec.name,
                                   radius_i=footprint(spec, scenario, idx[0]),
                                   radius_j=footprint(spec, scenario, idx[1]))

    return [
        TaskKind("circle", "keep a robot on a circle (eq. 10)", CircleParams,
                 build=lambda s, sc, idx: _core.Circle(idx[0], s.params["center"], s.params["radius"], name=s.name),
                 resolve=_resolve_circle,
                 meta={"error_unit": "m²",
                       "geometry": lambda t: {"circle": {"center": list(t.params["center"]),
                                                         "radius": t.params["radius"]}}}),
        TaskKind("obstacle", "keep a robot away from an obstacle (eq. 11)", ObstacleParams, build=obstacle,
                 distance_task=True, resolve=_resolve_obstacle),
        TaskKind("pair_avoidance", "keep two robots apart", PairParams, robots="pair", min_robots=2,
                 build=pair,
                 distance_task=True, resolve=_resolve_pair),
        TaskKind("goal", "bring a robot to a target (eq. 12)", GoalParams,
                 robots_required=lambda data: "targets" not in data,
                 build=lambda s, sc, idx: _core.Goal(idx[0], s.params["target"], name=s.name),
                 resolve=_resolve_goal,
                 meta={"geometry": lambda t: {"target": {"robot": t.robots[0],
                                                         "position": list(t.params["target"])}}}),
        TaskKind("mean", "bring the robots' centroid to a target (eqs. 13-14)", MeanParams, robots="group",
                 robots_required=lambda data: False,
                 build=lambda s, sc, idx: _core.Mean(s.params["target"], robots=idx, name=s.name),
                 resolve=_resolve_mean,
                 meta={"centroid": True, "geometry": lambda t: {"mean_target": list(t.params["target"])}}),
        TaskKind("variance", "spread the robots: variance of x and y (eqs. 15-16)", VarianceParams,
                 robots="group", robots_required=lambda data: False, min_robots=2,
                 build=lambda s, sc, idx: _core.Variance(s.params["target"], robots=idx, name=s.name),
                 resolve=_resolve_variance, meta={"error_unit": "m²", "geometry": _formation}),
        TaskKind("adjacent_distance", "space neighbouring robots (eqs. 17-18)", AdjacentParams, robots="group",
                 robots_required=lambda data: False, min_robots=2,
                 build=lambda s, sc, idx: _core.AdjacentDistance(float(s.params["target"]), robots=idx,
                                                                 name=s.name),
                 resolve=_resolve_adjacent, meta={"error_unit": "m²"}),
    ]


def task_model(kind: TaskKind, gain_union: Any) -> Any:
    """The model of one task kind: the common keys, then the kind's own."""
    bases: tuple[type[Section], ...] = (kind.model, TaskCommon) if kind.model is not None else (TaskCommon,)
    # Field definitions typed as Any: pydantic's create_model stubs differ between releases
    # (2.14 types them as TypeForm), and these annotations are built at run time.
    fields: dict[str, Any] = {
        "kind": (Literal[kind.name], Field(description="task kind")),
        "gain": (gain_union, Field(default=None, description="gain of the task (default: constant, alpha "
                                                             f"{facts.DEFAULT_ALPHA:g} 1/s)")),
    }
    model = create_model(
        f"{''.join(w.title() for w in kind.name.split('_'))}Task", __base__=bases,
        __doc__=kind.description or None, **fields,
    )
    # Section.what (a ClassVar): the pydantic plugin types a create_model() class without its bases' class variables
    model.what = f"{a(kind.name)} {kind.name} task"  # type: ignore[attr-defined]
    return model


# --------------------------------------------------------------------------
# Events
# --------------------------------------------------------------------------


class _EventBase(Section):
    what = "an event"
    expect = "an event {at, swap | remove | insert, duration}"
    at: Annotated[float, number("time of the edit", ge=0.0, unit="s")]
    swap: Omittable[Annotated[tuple[str, ...], BeforeValidator(lambda v: _pair(v)),
                    WithJsonSchema({"type": "array", "items": {"type": "string"}, "minItems": 2, "maxItems": 2,
                                    "description": "two task names whose priorities are exchanged"})]] = None
    remove: Annotated[Omittable[str], Name("task", "name of the task to remove")] = None
    insert: Any = None
    duration: Annotated[float, number("transition duration (0: abrupt)", ge=0.0, unit="s")] = 0.0
    shape: Annotated[str, choice(SHAPES.names, "transition shape", "ramp shape")] = "cosine"

    @model_validator(mode="after")
    def _one_edit(self) -> "_EventBase":
        given = [k for k in ("swap", "remove", "insert") if getattr(self, k) is not None]
        if not given:
            raise error("an event needs one of 'swap' [task, task], 'remove' (a task name) or 'insert' (a task)")
        if len(given) > 1:
            raise error(f"an event makes one edit: give either {' or '.join(repr(g) for g in given)}, not both",
                        given[1])
        if self.shape == "abrupt" and self.duration > 0.0:
            raise error(f"an abrupt edit has no duration: expected 0 (or omit it), got {fmt(self.duration)}",
                        "duration")
        return self

    @property
    def edit(self) -> str:
        return next(k for k in ("swap", "remove", "insert") if getattr(self, k) is not None)


def _pair(v: Any) -> tuple[str, str]:
    if not isinstance(v, list) or len(v) != 2:
        raise error(f"expected two task names [a, b], got {describe(v)}")
    for i, item in enumerate(v):
        if not isinstance(item, str) or not item.strip():
            raise error(f"expected a task name, got {describe(item)}", i)
    if v[0] == v[1]:
        raise error(f"expected two different tasks, got {v[0]!r} twice", 1)
    return (v[0], v[1])


# --------------------------------------------------------------------------
# The document
# --------------------------------------------------------------------------


class DocumentBase(Section):
    """A scenario file."""

    what = "a scenario"
    name: Annotated[Omittable[str], Name("scenario", "scenario name (default: the file name)")] = None
    description: Annotated[str, text("description", "one-line description")] = ""
    robots: Any
    obstacles: Any = None
    tasks: Any
    simulation: Simulation
    levels: Omittable[Annotated[dict[int, Level], BeforeValidator(_levels),
                      Field(description="settings per priority level (1 = highest)")]] = None
    events: Any = None
    notes: Omittable[Annotated[Union[str, list[str]], BeforeValidator(lambda v: _notes(v)),
                     Field(description="free text, ignored")]] = None
    geometry_note: Annotated[Omittable[str], text("geometry note", "free text, ignored")] = None
    limits: Omittable[Limits] = None
    sweep: Any = None  # the model of teamstack.sweep.spec (see _document)
    variants: Omittable[Annotated[list[Any], BeforeValidator(sequence("the list of variants")),
                        WithJsonSchema({"type": "array", "items": {"type": "object"},
                                        "description": "other runs: changes deep-merged into this scenario"})]] = None


def _notes(v: Any) -> Any:
    if isinstance(v, list):
        for i, item in enumerate(v):
            if not isinstance(item, str) or not item.strip():
                raise error(f"expected a non-empty string (a note), got {describe(item)}", i)
        return v
    if not isinstance(v, str) or not v.strip():
        raise error(f"expected free text (a string or a list of strings), got {describe(v)}")
    return v


class Variant(Section):
    """One variant: changes applied to the scenario (schema only; checked by the loader)."""

    what = "a variant"
    name: Annotated[str, Name("variant", "variant name (a directory name of its results)")]
    description: Annotated[str, text("description", "one-line description")] = ""
    remove_tasks: Omittable[list[str]] = Field(default=None, description="tasks to leave out (entry or expanded names)")
    tasks: Omittable[dict[str, dict[str, Any]]] = Field(default=None,
                                                       description="changes per task entry (null removes a key)")
    simulation: Omittable[dict[str, Any]] = Field(default=None, description="changes to the simulation settings")
    obstacles: Omittable[dict[str, dict[str, Any]]] = Field(default=None, description="changes per obstacle")


def _sweep_model() -> Any:
    from ..sweep.spec import SweepSpec  # the sweep: block's model (its paths are checked by teamstack.sweep)
    return SweepSpec


@lru_cache(maxsize=8)
def _document(version: int, lazy: bool) -> Any:
    """The model of a scenario file from the registries at ``version``.

    Two forms of one definition, told apart by the ``sweep:`` block only: ``lazy=False`` holds the
    sweep's model (teamstack.sweep.spec; the JSON Schema is written from this form), ``lazy=True``, the
    model files are validated with, validates a ``sweep:`` block with that model on first use
    (:func:`~.schema.validated_by`: the same checks and messages), so that reading a file without one
    neither imports teamstack.sweep nor builds the sweep's validator.
    """
    gain = tagged(GAINS, "type", "a gain", " (constant or tbg)" if GAINS.names() == ("constant", "tbg") else "")
    tasks = [task_model(kind, gain) for kind in TASK_KINDS]
    task_union = tasks[0] if len(tasks) == 1 else Annotated[Union[tuple(tasks)], Field(discriminator="kind")]

    def task_check(v: Any) -> Any:
        if not isinstance(v, dict):
            raise error(f"expected a task (a mapping of keys to values), got {describe(v)}")
        return _task_tag(v)

    # the models below are built at run time from the registries: no static type to check them against
    task_type: Any = Annotated[task_union, BeforeValidator(task_check)]
    robot: Any = tagged(ROBOT_MODELS, "model", "a robot")
    event: Any = create_model("Event", __base__=_EventBase,
                              insert=(task_type, Field(default=None, description="a task, as in `tasks`")))
    sweep: Any = Annotated[Any, validated_by(lambda v: _sweep_model())] if lazy else _sweep_model()
    document_fields: dict[str, Any] = {  # typed as Any: see task_model
        "robots": (Annotated[list[robot], BeforeValidator(sequence(
            "the list of robots", empty="expected at least one robot, got an empty list"))],
            Field(description="the team, in order")),
        "obstacles": (Annotated[list[Obstacle], BeforeValidator(sequence("the list of obstacles"))],
                      Field(default=None, description="point obstacles")),
        "tasks": (Annotated[list[task_type], BeforeValidator(sequence(
            "the list of tasks", empty="expected at least one task, got an empty list"))],
            Field(description="the hierarchy: each task with its priority level")),
        "events": (Annotated[list[event], BeforeValidator(sequence("the list of events"))],
                   Field(default=None, description="edits of the stack at given times: swap, remove, insert")),
        # omittable (default None; a null is refused by the sweep's model), as Omittable[...] writes it
        "sweep": (Annotated[sweep, Field(description="a parameter sweep over this scenario, run by "
                                         "'teamstack sweep' (docs/sweeps.md)")], None),
    }
    doc = create_model("ScenarioFile", __base__=DocumentBase, **document_fields)
    return doc, task_type, event


def _task_tag(v: dict[Any, Any]) -> dict[Any, Any]:
    if "kind" not in v:
        raise error(f"missing required key 'kind' in a task (one of: {', '.join(TASK_KINDS.names())})", "kind")
    k = v["kind"]
    pool = TASK_KINDS.names()
    if not isinstance(k, str):
        raise error(f"expected a task kind (one of: {', '.join(pool)}), got {describe(k)}", "kind")
    if k not in pool:
        raise error(f"unknown task kind {k!r}{did_you_mean(k, pool)} (valid: {', '.join(pool)})", "kind")
    return v


def document_model() -> Any:
    """The model scenario files are validated with, from the registries as they are now."""
    return _document(registry_version(), True)[0]


def task_entry_model() -> Any:
    """The (tagged union) type of one task entry."""
    return _document(registry_version(), True)[1]


def json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of the scenario format."""
    schema = _document(registry_version(), False)[0].model_json_schema()
    variant = Variant.model_json_schema()
    schema.setdefault("$defs", {}).update(variant.pop("$defs", {}))
    schema["$defs"]["Variant"] = variant
    schema["properties"]["variants"]["items"] = {"$ref": "#/$defs/Variant"}
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "teamstack scenario"
    return schema


def _install_builtins() -> None:
    GAINS.register(Entry("constant", "e_dot* = -alpha e (exponential convergence)", ConstantGain,
                         build=lambda g: _core.Constant(g.alpha)))
    GAINS.register(Entry("tbg", "time base generator: e reaches delta/(1+delta) of e(t0) at tf", TbgGain,
                         build=lambda g: _core.TBG(g.t0, g.tf, g.alpha0, g.delta)))
    ROBOT_MODELS.register(Entry("single_integrator", "q_dot = u", SingleIntegratorRobot,
                                build=lambda r: _core.RobotParams("single_integrator", radius=r.radius,
                                                                  wheel_time_constant=r.wheel_time_constant)))
    ROBOT_MODELS.register(Entry(
        "unicycle", "differential drive controlled at the point `lookahead` ahead of the axle", UnicycleRobot,
        build=lambda r: _core.RobotParams(
            "unicycle", lookahead=r.lookahead, axle_length=r.axle_length,
            **({} if r.wheel_diameter is None else {"wheel_diameter": r.wheel_diameter}),
            max_wheel_speed=r.max_wheel_speed, wheel_time_constant=r.wheel_time_constant, radius=r.radius)))
    for kind in builtin_task_kinds():
        register_task_kind(kind)


if not TASK_KINDS.names():
    _install_builtins()
