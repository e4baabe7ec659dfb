"""The parsed scenario: a tree of frozen dataclasses with every default filled in.

:func:`~teamstack.scenario.load_scenario` returns a :class:`Scenario`; the
simulation builds the controller from it without further checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from .. import _core
from ..errors import RobotIndexError, ScenarioError
from .facts import DEFAULT_ALPHA, DEFAULT_ALPHA0, DEFAULT_DELTA, DEFAULT_DT, DEFAULT_LOOKAHEAD, DEFAULT_TRANSITION_CAP
from .registry import MOTIONS
from .yamltree import did_you_mean

BASE_RUN = "base"
"""Name of the unchanged scenario among its variants (reserved)."""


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
    waypoint afterwards. ``speed`` is the speed along the waypoints when the
    file gave one (``times`` are then derived from it), None when it gave times.
    """

    name: str
    position: tuple[float, float]
    safety_distance: float
    motion: str = "static"
    velocity: tuple[float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] | None = None
    times: tuple[float, ...] | None = None
    speed: float | None = None

    def path(self) -> Any:
        """The core's reference path of the obstacle (a :class:`teamstack.Path`), from its motion's entry."""
        return MOTIONS[self.motion].make(self)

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
        from .serialize import _to_dict  # serialize builds on this module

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
        from .serialize import _with_overrides

        return _with_overrides(self, overrides)


