"""From the validated document model to the spec tree: the schema check (pydantic,
messages at ``file:line: key``), then robots, obstacles, tasks (their expansion,
triggers, giving way) and levels, checked across sections.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NoReturn, Sequence

from pydantic import ValidationError

from .. import _core
from . import facts
from .facts import DEFAULT_ALPHA, DEFAULT_ALPHA0, DEFAULT_DELTA, TBG_PEAK
from .models import ALL, document_model
from .registry import POLICIES, TASK_KINDS, TaskContext
from .registry import PRESETS as _PRESET_REGISTRY
from .schema import TAG_KEYS, explain
from .schema import a as _a
from .schema import fmt as _fmt
from .spec import ActivationSpec, GainSpec, LevelSpec, LimitsSpec, ObstacleSpec, RobotSpec, TaskSpec, TransitionSpec
from .yamltree import Invalid, Node, did_you_mean, to_plain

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


_TAG_KEYS = TAG_KEYS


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
    message, loc, at = explain(exc.errors()[0])
    line, key = _where(root, loc, at)
    return Invalid(message, line, key)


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
        return ObstacleSpec(m.name, position, m.safety_distance, "waypoints", None, points, times, m.speed)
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
        if _one_pair_set(robots, barrier, transition, yield_to):
            return [make(name, robots, {})]
        return [make(f"{name}_{a}_{b}", (a, b), {}) for i, a in enumerate(robots) for b in robots[i + 1:]]
    return [make(name, robots, {})]


def _one_pair_set(robots: Sequence[str], barrier: float | None, transition: TransitionSpec,
                  yield_to: Sequence[str]) -> bool:
    """Whether a pair_avoidance entry over three or more robots is one task over all its pairs
    (a core ``PairAvoidanceSet``, docs/scenarios.md#several-robots-in-one-entry) instead of one task per pair.

    The set keeps, per pair, the same barrier row (same γ, safety distance and footprints) as
    the pair's own task would, so it is used exactly when the two mean the same: the barrier
    form (no trigger), no transition ramp (a ramping set bounds each row from the previous
    command, a ramping pair task from the motion of the rest of the stack) and no giving way
    (which ramps too)."""
    return len(robots) >= 3 and barrier is not None and transition.duration == 0.0 and not yield_to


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
