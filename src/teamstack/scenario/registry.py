"""Registries of the scenario format: one per concept.

Each concept of a scenario (task kind, gain type, reference motion of an
obstacle, robot model, robot preset, activation policy, transition shape,
integrator) has a :class:`Registry` of named entries. An entry owns

- its **schema**: a :class:`~teamstack.scenario.schema.Section` model of its
  keys (types, units, ranges, descriptions), from which the validator, the
  JSON Schema (``teamstack schema``) and the key reference of
  ``docs/scenarios.md`` are made;
- the **builder** of its core object (a ``_core`` task, gain, path or robot
  model);
- its **metadata**: how plots draw it, whether it is a distance task, how
  many robots it takes.

The loader, the simulation and the CLI look entries up here; there is no
``if kind == ...`` elsewhere. Adding a task kind is one C++ class (or a
:class:`teamstack.tasks.Custom`) plus one :func:`register_task_kind` call: see
``docs/extending.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Generic, Iterator, Mapping, Optional, Sequence, TypeVar

from .. import _core
from ..errors import InvalidArgumentError
from . import facts
from .yamltree import did_you_mean

if TYPE_CHECKING:  # pragma: no cover
    from .schema import Section
    from .spec import ObstacleSpec, TaskSpec

__all__ = ["Entry", "TaskKind", "Registry", "TASK_KINDS", "GAINS", "MOTIONS", "ROBOT_MODELS", "PRESETS",
           "POLICIES", "SHAPES", "INTEGRATORS", "register_task_kind", "registry_version", "Resolved",
           "TaskContext", "geometry", "is_distance_task", "error_unit", "kind_flag"]

_version = 0


def registry_version() -> int:
    """Increases whenever an entry is registered (the document schema is rebuilt then)."""
    return _version


@dataclass(frozen=True)
class Entry:
    """A named entry of a registry.

    ``model`` is the schema of the entry's own keys (a ``Section`` subclass,
    or ``None`` for an entry without keys), ``build`` makes the entry's core
    object and ``meta`` holds anything else layers look up (plot hooks...).
    """

    name: str
    description: str = ""
    model: Optional[type[Section]] = None
    build: Optional[Callable[..., Any]] = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def make(self, *args: Any) -> Any:
        """The entry's core object: ``build(*args)`` (an entry without a builder has none)."""
        if self.build is None:
            raise InvalidArgumentError(f"{self.name!r} has no build function")
        return self.build(*args)


E = TypeVar("E", bound=Entry)


class Registry(Generic[E]):
    """Named entries of one concept, in registration order."""

    def __init__(self, concept: str) -> None:
        self.concept = concept
        self._entries: dict[str, E] = {}

    def register(self, entry: E, *, replace: bool = False) -> E:
        """Add ``entry`` (``replace=True`` to redefine an existing name); returns it."""
        global _version
        if not isinstance(entry.name, str) or not entry.name.isidentifier():
            raise InvalidArgumentError(f"{self.concept} name: expected an identifier, got {entry.name!r}")
        if entry.name in self._entries and not replace:
            raise InvalidArgumentError(f"{self.concept} {entry.name!r} is already registered "
                                       "(pass replace=True to redefine it)")
        self._entries[entry.name] = entry
        _version += 1
        return entry

    def unregister(self, name: str) -> None:
        """Remove an entry (for tests and plug-ins that clean up after themselves)."""
        global _version
        self[name]
        del self._entries[name]
        _version += 1

    def __getitem__(self, name: str) -> E:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise InvalidArgumentError(f"unknown {self.concept} {name!r}{did_you_mean(name, self._entries)} "
                                       f"(valid: {', '.join(self._entries)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[E]:
        return iter(list(self._entries.values()))

    def __len__(self) -> int:
        return len(self._entries)

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)


# --------------------------------------------------------------------------
# Task kinds
# --------------------------------------------------------------------------


@dataclass
class Resolved:
    """Kind-specific values of one task entry, once checked against the rest of the file.

    ``params`` are shared by every task the entry expands to; ``per_robot``
    adds values for one robot (goal ``targets``); ``robots`` replaces the
    entry's robots when the kind derives them (goal ``targets`` without
    ``robots``); ``safety_distance`` [m] is set for distance tasks.
    """

    params: dict[str, Any]
    per_robot: dict[str, dict[str, Any]] = field(default_factory=dict)
    robots: Optional[list[str]] = None
    safety_distance: Optional[float] = None


@dataclass
class TaskContext:
    """What a kind's ``resolve`` may look at, and how it reports a problem.

    ``fail(keys, message)`` raises the scenario error at a key of the task
    entry (``("robots",)``, ``("targets", "R5")``).
    """

    robots: tuple[str, ...]
    obstacles: Mapping[str, "ObstacleSpec"]
    entry_robots: list[str]
    robots_given: bool
    as_all: bool
    fail: Callable[[Sequence[Any], str], Any]


@dataclass(frozen=True)
class TaskKind(Entry):
    """A task kind.

    ``model`` holds the kind's own keys (beside the common task keys).
    ``robots``: ``"one"`` (a task on one robot; several robots or ``all``
    expand to one task each, named ``<name>_<robot>``), ``"pair"`` (two
    robots; more expand to one task per pair) or ``"group"`` (one task over a
    group of robots, by default the whole team). ``robots_required``: whether
    the entry must name its robots. ``min_robots``: fewest robots.
    ``distance_task``: the task keeps a safety distance and accepts a
    ``trigger``. ``resolve(model, ctx) -> Resolved`` checks the kind's values
    against the rest of the file; ``build(spec, scenario, robot_index) ->
    _core.Task`` makes the core task; ``meta["geometry"](spec) -> dict``
    tells plots what to draw (``{"circle": ...}``, ``{"target": ...}``...).
    """

    robots: str = "one"
    robots_required: Callable[[Mapping[str, Any]], bool] = lambda data: True
    min_robots: int = 1
    distance_task: bool = False
    resolve: Optional[Callable[[Any, TaskContext], Resolved]] = None


TASK_KINDS: Registry[TaskKind] = Registry("task kind")
GAINS: Registry[Entry] = Registry("gain type")
MOTIONS: Registry[Entry] = Registry("reference motion")
ROBOT_MODELS: Registry[Entry] = Registry("robot model")
PRESETS: Registry[Entry] = Registry("robot preset")
POLICIES: Registry[Entry] = Registry("activation policy")
SHAPES: Registry[Entry] = Registry("transition shape")
INTEGRATORS: Registry[Entry] = Registry("integrator")


def register_task_kind(kind: TaskKind, *, replace: bool = False) -> TaskKind:
    """Register a task kind (see :class:`TaskKind` and ``docs/extending.md``)."""
    if kind.model is None or kind.build is None:
        raise InvalidArgumentError(f"task kind {kind.name!r}: needs a model (its keys) and a build function")
    if kind.robots not in ("one", "pair", "group"):
        raise InvalidArgumentError(f"task kind {kind.name!r}: robots must be 'one', 'pair' or 'group', "
                                   f"got {kind.robots!r}")
    return TASK_KINDS.register(kind, replace=replace)


# --------------------------------------------------------------------------
# Built-in entries (their models live in models.py, which imports this module)
# --------------------------------------------------------------------------


def _path(spec: "ObstacleSpec") -> _core.Path:
    return MOTIONS[spec.motion].make(spec)


def _install_builtins() -> None:
    """Entries without a model of their own (models.py registers gains, robot models and task kinds)."""
    # reference motions of obstacles
    MOTIONS.register(Entry("static", "a fixed point", build=lambda o: _core.Path.fixed(o.position)))
    MOTIONS.register(Entry("velocity", "position + velocity * t",
                           build=lambda o: _core.Path.constant_velocity(o.position, o.velocity, 0.0)))
    MOTIONS.register(Entry("waypoints", "piecewise linear through waypoints at times, held at the ends",
                           build=lambda o: _core.Path.waypoints([list(p) for p in o.waypoints], list(o.times))))
    for name in facts.PRESET_NAMES:
        values = facts.preset(name)
        PRESETS.register(Entry(name, f"axle {values['axle_length']:g} m, wheels {values['wheel_diameter']:g} m, "
                                     f"{values['max_wheel_speed']:g} m/s", meta=values))
    # activation policies of distance tasks and transition shapes
    POLICIES.register(Entry("early", "switch on at activation_distance, before the safety distance is reached",
                            meta={"default_distance": lambda safety: safety + facts.EARLY_MARGIN,
                                  "strict": True}))
    POLICIES.register(Entry("paper", "switch on when the safety distance is reached",
                            meta={"default_distance": lambda safety: safety, "strict": False}))
    for shape, text in (("cosine", "half-cosine ramp"), ("quintic", "quintic smoothstep ramp"),
                        ("abrupt", "a step (no transition)")):
        SHAPES.register(Entry(shape, text))
    for integrator, text in (("rk4", "classical Runge-Kutta"), ("euler", "explicit Euler")):
        INTEGRATORS.register(Entry(integrator, text))


_install_builtins()


def is_distance_task(kind: str) -> bool:
    """Whether tasks of ``kind`` keep a safety distance (signed errors, triggers); False if unknown."""
    return kind in TASK_KINDS and TASK_KINDS[kind].distance_task


def error_unit(kind: str) -> str:
    """Unit of a task's error, for axis labels (``meta["error_unit"]``, default m)."""
    return TASK_KINDS[kind].meta.get("error_unit", "m") if kind in TASK_KINDS else "m"


def kind_flag(kind: str, key: str) -> bool:
    """A boolean of a kind's metadata (``meta["centroid"]``: the plots draw the team's centroid)."""
    return bool(TASK_KINDS[kind].meta.get(key, False)) if kind in TASK_KINDS else False


def geometry(task: "TaskSpec") -> dict[str, Any]:
    """What plots draw for a task (from its kind's ``meta["geometry"]``; ``{}`` if nothing)."""
    hook = TASK_KINDS[task.kind].meta.get("geometry") if task.kind in TASK_KINDS else None
    return dict(hook(task)) if hook is not None else {}
