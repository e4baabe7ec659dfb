"""One scenario from its document: robots, obstacles, tasks, levels and events in
turn, then the checks across them (names, giving way). Variants are built on it
(:mod:`~teamstack.scenario.merge`)."""

from __future__ import annotations

from typing import Any, Sequence

from .events import _events
from .spec import Scenario, SimulationSpec, TaskSpec
from .validate import _Context, _levels, _obstacle_spec, _robot_spec, _tasks_of, _validate, _Warnings, _where
from .yamltree import Node, did_you_mean, fail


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
