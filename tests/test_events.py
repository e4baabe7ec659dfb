"""Events in scenarios (swap, remove, insert at given times) and the per-step callback.

The continuity check follows the paper's claim for smooth transitions: with a
ramp of fixed duration, the largest change of the commanded velocity between
two control ticks is proportional to the control period (it halves when the
period halves), while an abrupt edit jumps by the same amount at any period.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import teamstack as ts
from teamstack import _core, cli
from teamstack.errors import ScenarioError, TeamstackError
from teamstack.scenario import parse_dict, parse_scenario
from teamstack.sim.simulate import StepEditor
from pathlib import Path

EVENTS = Path(__file__).parent / "data" / "scenarios" / "events.yaml"
TIMES = (8.0, 12.0, 15.0)


def largest_steps(scenario, cp: float) -> np.ndarray:
    """Largest per-tick change of any robot's commanded velocity in the 1.5 s after each event."""
    r = ts.simulate(scenario.with_overrides({"simulation.control_period": cp, "simulation.dt": cp}))
    jump = np.linalg.norm(np.diff(r.qdot, axis=0), axis=2).max(axis=1)
    out = []
    for at in TIMES:
        k = int(round(at / cp))
        out.append(jump[k - 2:k + int(round(1.5 / cp))].max())
    return np.array(out)


def abrupt(scenario):
    d = scenario.to_dict()
    for e in d["events"]:
        e.update(duration=0.0, shape="abrupt")
    return parse_dict(d)


def test_events_are_parsed_in_time_order() -> None:
    s = ts.load_scenario(EVENTS)
    assert [(e.at, e.edit) for e in s.events] == [(8.0, "insert"), (12.0, "swap"), (15.0, "remove")]
    ins, swap, rem = s.events
    assert [t.name for t in ins.insert] == ["centre"] and ins.insert[0].robots == ("R2", "R3")
    assert ins.anchor == ("circle_R1",) and ins.duration == 1.0  # level 1 holds circle_R1 then
    assert swap.tasks == ("circle_R1", "goal_R1") and rem.tasks == ("goal_R3",) and rem.duration == 0.5
    assert parse_dict(s.to_dict(), source=s.source) == s


def test_smooth_events_halve_the_largest_velocity_step() -> None:
    s = ts.load_scenario(EVENTS)
    coarse, fine = largest_steps(s, 0.01), largest_steps(s, 0.005)
    assert np.all(coarse > 0)
    np.testing.assert_allclose(fine / coarse, 0.5, atol=0.05)
    # the same edits made abruptly jump by the same amount whatever the period
    coarse, fine = largest_steps(abrupt(s), 0.01), largest_steps(abrupt(s), 0.005)
    np.testing.assert_allclose(fine / coarse, 1.0, atol=0.05)
    assert coarse.min() > 0.5


def test_events_act_on_the_stack() -> None:
    r = ts.simulate(ts.load_scenario(EVENTS))
    names = r.task_names
    assert names == ["circle_R1", "goal_R1", "goal_R2", "goal_R3", "centre"]
    act = {n: r.activation[:, i] for i, n in enumerate(names)}
    t = r.t
    # inserted task: absent before 8 s, ramped in over 1 s, then fully active
    assert np.all(act["centre"][t < 8.0] == 0.0) and np.all(act["centre"][t >= 9.0] == 1.0)
    assert 0.0 < act["centre"][np.searchsorted(t, 8.5)] < 1.0
    # removed task: active until 15 s, ramped out over 0.5 s (half-cosine: 1/2 halfway), then gone
    assert np.all(act["goal_R3"][t < 15.0] == 1.0) and np.all(act["goal_R3"][t >= 15.5] == 0.0)
    assert act["goal_R3"][np.searchsorted(t, 15.25)] == pytest.approx(0.5, abs=1e-9)
    assert np.all(np.diff(act["goal_R3"][(t >= 15.0) & (t <= 15.5)]) < 0)
    # the swap lets goal_R1 pull R1 off the unit circle after 12 s
    radius = np.linalg.norm(r.q[:, 0, :], axis=1)
    assert abs(radius[np.searchsorted(t, 11.9)] - 1.0) < 1e-3
    assert np.linalg.norm(r.q[-1, 0] - [2.0, 0.0]) < 0.1


def test_a_swap_leaves_no_empty_level() -> None:
    levels = []
    ts.simulate(ts.load_scenario(EVENTS), on_step=lambda t, ed: levels.append((t, ed.num_levels)))
    counts = dict(levels)
    # levels: {circle, centre} 1, goals 2; the swap adds a level below goal_R1's, the old one
    # holds centre still, so after the ramp there are 3 levels and none is empty
    assert counts[11.0] == 2 and counts[14.0] == 3
    c = _core.Controller(1)
    c.add_level()
    c.add_level()
    c.add_task(_core.Goal(0, [1.0, 0.0], name="A"), 1)
    c.add_task(_core.Circle(0, [0.0, 0.0], 1.0, name="B"), 2)
    q = np.zeros((1, 2))
    c.step(0.0, q)
    c.swap("A", "B", 0.1, 0.2)
    for k in range(1, 5):
        c.step(0.1 * k, q)
    assert c.num_levels == 2
    assert [(s.name, s.level) for s in c.status()] == [("B", 1), ("A", 2)]


def test_events_run_from_the_cli(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert cli.main(["run", str(EVENTS), "--out", str(out), "--no-plot", "--quiet"]) == 0
    res = ts.load_result(out)
    assert "centre" in res.task_names


def test_on_step_edits_from_python() -> None:
    s = ts.load_scenario(EVENTS)
    seen: list[Any] = []

    def edit(t, editor):
        if abs(t - 5.0) < 1e-9:
            editor.remove("goal_R2", duration=0.5)
        if t > 6.0 and not seen:
            seen.append(editor.has_task("goal_R2"))

    r = ts.simulate(s, on_step=edit)
    i = r.task_names.index("goal_R2")
    assert np.all(r.activation[r.t < 5.0, i] == 1.0) and np.all(r.activation[r.t > 5.6, i] == 0.0)
    assert seen == [False]
    editor_api = {n for n in dir(StepEditor) if not n.startswith("_")}
    assert not editor_api & {"step", "reset", "clear", "add_task", "add_level"}


def test_on_step_errors_propagate() -> None:
    s = ts.load_scenario(EVENTS)

    def bad(t, editor):
        if t > 1.0:
            editor.swap("goal_R1", "goal_R2")  # same level: refused by the controller

    with pytest.raises(TeamstackError, match="same level"):
        ts.simulate(s, on_step=bad)

    def boom(t, editor):
        raise KeyError("mine")

    with pytest.raises(KeyError, match="mine"):
        ts.simulate(s, on_step=boom)
    ts.simulate(s.with_overrides({"simulation.duration": 16.0}))  # the library keeps working


BASE = EVENTS.read_text(encoding="utf-8").split("events:")[0]
TAIL = "simulation: {duration: 18.0, dt: 0.01, control_period: 0.01}\n"


@pytest.mark.parametrize("events, key, pieces", [
    ("  - {at: 12.0, swap: [circle_R1, goal_R9]}\n", "events[0].swap[1]", ["no task 'goal_R9'", "did you mean"]),
    ("  - {at: 12.0, swap: [goal_R2, goal_R1]}\n", "events[0].swap", ["same level"]),
    ("  - {at: 12.0, remove: goal_R3}\n  - {at: 13.0, remove: goal_R3}\n", "events[1].remove",
     ["no task 'goal_R3' at t = 13 s"]),
    ("  - {at: 30.0, remove: goal_R3}\n", "events[0].at", ["duration = 18 s"]),
    ("  - {at: 1.0, remove: goal_R3, swap: [circle_R1, goal_R1]}\n", "events[0].remove", ["one edit"]),
    ("  - {at: 1.0}\n", "events[0]", ["needs one of 'swap'"]),
    ("  - {at: 1.0, remov: goal_R3}\n", "events[0].remov", ["did you mean 'remove'?"]),
    ("  - {at: -1.0, remove: goal_R3}\n", "events[0].at", ["expected a number >= 0 [s], got -1"]),
    ("  - {at: 1.0, insert: {name: goal_R2, kind: goal, robots: R2, target: [0, 0], level: 2}}\n",
     "events[0].insert.name", ["already exists"]),
    ("  - {at: 1.0, insert: {name: g, kind: goal, robots: R2, target: [0, 0], level: 7}}\n",
     "events[0].insert.level", ["a level the stack has"]),
    ("  - {at: 1.0, insert: {name: g, kind: gaol, robots: R2, target: [0, 0], level: 2}}\n",
     "events[0].insert.kind", ["did you mean 'goal'?"]),
    ("  - {at: 1.0, insert: {name: g, kind: goal, robots: [R2, R3], targets: {R2: [0, 0], R3: [1, 1]}, "
     "level: 2}}\n", "events[0].insert.robots", ["must be one task"]),
    ("  - {at: 1.0, remove: goal_R3, duration: 1.0, shape: abrupt}\n", "events[0].duration", ["abrupt"]),
])
def test_event_errors(events: str, key: str, pieces: list) -> None:
    text = BASE + "events:\n" + events + TAIL
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="ev.yaml")
    err = info.value
    assert err.key == key, str(err)
    assert err.line is not None and str(err).startswith(f"ev.yaml:{err.line}: {key}: ")
    for piece in pieces:
        assert piece in str(err), str(err)


def test_new_lowest_level_and_levels_after_a_swap() -> None:
    text = BASE + """events:
  - {at: 2.0, insert: {name: spread, kind: variance, robots: all, target: [0.3, 0.3], level: 3}, duration: 0.5}
  - {at: 4.0, swap: [circle_R1, goal_R1], duration: 0.5}
  - {at: 6.0, insert: {name: later, kind: goal, robots: R2, target: [0, 0], level: 1}}
""" + TAIL
    s = parse_scenario(text)
    assert s.events[0].anchor == ()  # level 3 is a new lowest level
    # circle_R1 moved below goal_R1 and its old level, left empty, went with it: level 1 is circle_R1's
    assert s.events[2].anchor == ("circle_R1",)
    with pytest.raises(ScenarioError, match=r"\(2, 1, 3\) or 4 for a new lowest level, got 5"):
        parse_scenario(text.replace("target: [0, 0], level: 1", "target: [0, 0], level: 5"))
    levels: dict[str, int] = {}

    def look(t, editor):
        if t >= 7.0 and not levels:
            levels.update({st.name: st.level for st in editor.status()})

    r = ts.simulate(s.with_overrides({"simulation.duration": 8.0}), on_step=look)
    assert {"spread", "later"} <= set(r.task_names)
    assert levels["later"] == levels["circle_R1"] == levels["goal_R1"] + 1 == levels["spread"] - 1
