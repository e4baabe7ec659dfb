"""Events of a scenario (``events:``): insertions, removals and swaps at given
times, checked in time order against the stack as the earlier events leave it.
"""

from __future__ import annotations

from typing import Any, Sequence

from .schema import fmt as _fmt
from .spec import EventSpec, LevelSpec, TaskSpec
from .validate import _Context, _tasks_of
from .yamltree import did_you_mean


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


