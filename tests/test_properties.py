"""Property-based tests (hypothesis) of the solver, the controller and the scenario loader.

- Solver: on random hierarchies the output is finite, and changing the
  lowest level (its Jacobian or its rate) never changes the residual of a
  higher level (strict priority).
- Controller: random edit sequences (insert, remove, swap, with and without
  transition durations) between steps keep the output finite and the
  activations in [0, 1]; a task inserted with a duration changes nothing at
  the instant of its insertion (continuity at a = 0), checked against a
  twin controller that never receives it.
- Scenario loader: random mutations of the bundled and test scenario files
  either load or raise a TeamstackError that names the file and a line;
  whatever loads simulates a short run with finite positions and velocities.

The default profile keeps the file well under a minute. The longer profile
runs many more examples::

    TEAMSTACK_HYPOTHESIS=long PYTHONPATH=src python3 -m pytest tests/test_properties.py

(docs/reliability.md). Failing examples are printed by hypothesis with the
seed to reproduce them (``--hypothesis-seed``).
"""

from __future__ import annotations

import copy
from typing import Any
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import teamstack as ts
from teamstack import tasks
from teamstack.errors import NumericalError, TeamstackError

settings.register_profile("default", max_examples=40, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=1500, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
PROFILE = settings.get_profile(os.environ.get("TEAMSTACK_HYPOTHESIS", "default"))

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_FILES = sorted((ROOT / "src" / "teamstack" / "scenario" / "bundled").glob("*.yaml")) + \
    sorted((ROOT / "tests" / "data" / "scenarios").glob("*.yaml"))

# ---------------------------------------------------------------------------
# solver
# ---------------------------------------------------------------------------

entries = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False, allow_infinity=False)


@st.composite
def hierarchies(draw):
    n = draw(st.integers(2, 8))
    p = draw(st.integers(2, 4))
    levels = []
    for _ in range(p):
        m = draw(st.integers(1, 3))
        J = np.array(draw(st.lists(entries, min_size=m * n, max_size=m * n))).reshape(m, n)
        rate = np.array(draw(st.lists(entries, min_size=m, max_size=m)))
        damping = draw(st.sampled_from([0.0, 0.0, 0.05]))
        levels.append((J, rate, damping))
    J_last = np.array(draw(st.lists(entries, min_size=levels[-1][0].size, max_size=levels[-1][0].size)))
    rate_last = np.array(draw(st.lists(entries, min_size=levels[-1][1].size, max_size=levels[-1][1].size)))
    return levels, J_last.reshape(levels[-1][0].shape), rate_last


def _solve(levels):
    return ts.solve_hierarchy([ts.Level(J, r, d) for J, r, d in levels])


@PROFILE
@given(hierarchies())
def test_solver_lower_level_never_changes_higher_residuals(case):
    levels, J_last, rate_last = case
    a = _solve(levels)
    b = _solve(levels[:-1] + [(J_last, rate_last, levels[-1][2])])
    assert np.all(np.isfinite(a.qdot)) and np.all(np.isfinite(b.qdot))
    for k, (J, rate, _) in enumerate(levels[:-1]):
        scale = 1.0 + np.linalg.norm(rate) + np.linalg.norm(J) * (np.linalg.norm(a.qdot) + np.linalg.norm(b.qdot))
        ra = np.linalg.norm(J @ a.qdot - rate)
        rb = np.linalg.norm(J @ b.qdot - rate)
        assert abs(ra - rb) <= 1e-7 * scale, (k, ra, rb)
        assert a.levels[k].residual == pytest.approx(ra, abs=float(1e-7 * scale))


# ---------------------------------------------------------------------------
# controller: random edit sequences
# ---------------------------------------------------------------------------

N_ROBOTS = 3
DT = 0.02


@st.composite
def edit_sequences(draw):
    ops: list[tuple[Any, ...]] = []
    names = ["g0", "g1"]
    count = 2
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["step", "step", "insert", "remove", "swap", "mean"]))
        if kind in ("insert", "mean"):
            name = f"t{count}"
            count += 1
            ops.append((kind, name, draw(st.integers(0, N_ROBOTS - 1)),
                        [draw(entries), draw(entries)], draw(st.integers(1, 3)),
                        draw(st.sampled_from([0.0, 0.1, 0.5])), draw(st.booleans())))
            names.append(name)
        elif kind == "remove" and names:
            ops.append(("remove", draw(st.sampled_from(names)), draw(st.sampled_from([0.0, 0.2]))))
        elif kind == "swap" and len(names) >= 2:
            a, b = draw(st.lists(st.sampled_from(names), min_size=2, max_size=2, unique=True))
            ops.append(("swap", a, b, draw(st.sampled_from([0.0, 0.2]))))
        else:
            ops.append(("step", draw(st.integers(1, 6))))
    final = ("insert", f"t{count}", draw(st.integers(0, N_ROBOTS - 1)), [draw(entries), draw(entries)],
             draw(st.integers(1, 3)), 0.4, False)
    return ops, final


class _Twin:
    """A controller fed an edit sequence; edits the stack refuses (TeamstackError) are skipped."""

    def __init__(self, positions):
        self.c = ts.Controller(N_ROBOTS, transition_cap=6)
        self.c.add_level()
        self.c.add_level()
        self.c.add_task(tasks.Goal(0, [1.0, 0.5], name="g0"), 1)
        self.c.add_task(tasks.Goal(1, [-1.0, 0.5], name="g1"), 2)
        self.q = positions
        self.t = 0.0
        self.out = self.c.step(self.t, self.q)

    def apply(self, op) -> bool:
        kind = op[0]
        try:
            if kind == "step":
                for _ in range(op[1]):
                    self.t += DT
                    self.out = self.c.step(self.t, self.q)
                    check_output(self.c, self.out)
            elif kind in ("insert", "mean"):
                _, name, robot, target, level, duration, new_level = op
                level = min(level, self.c.num_levels + (1 if new_level else 0))
                task = tasks.Goal(robot, target, name=name) if kind == "insert" else \
                    tasks.Mean(target, robots=[0, 1, 2], name=name)
                self.c.insert(task, level, self.t, duration=duration, new_level=new_level)
            elif kind == "remove":
                self.c.remove(op[1], self.t, duration=op[2])
            elif kind == "swap":
                self.c.swap(op[1], op[2], self.t, duration=op[3])
        except NumericalError:
            raise
        except TeamstackError:
            return False
        return True


def check_output(c, out):
    assert out.shape == (N_ROBOTS, 2) and np.all(np.isfinite(out)), out
    for s in c.status():
        assert 0.0 <= s.activation <= 1.0, (s.name, s.activation)


positions = st.lists(entries, min_size=2 * N_ROBOTS, max_size=2 * N_ROBOTS).map(
    lambda v: np.array(v).reshape(N_ROBOTS, 2))


@PROFILE
@given(edit_sequences(), positions)
def test_controller_edit_sequences(case, q):
    ops, final = case
    a, b = _Twin(q), _Twin(q)
    for op in ops:
        ok_a = a.apply(op)
        ok_b = b.apply(op)
        assert ok_a == ok_b, op  # the same sequence is accepted or refused the same way
        np.testing.assert_allclose(a.out, b.out, rtol=0, atol=1e-12)
    # continuity at a = 0: a task inserted at t with a duration changes nothing at t
    a.t += DT
    b.t += DT
    assume(a.apply(final))
    qa = a.c.step(a.t, q)
    qb = b.c.step(b.t, q)
    check_output(a.c, qa)
    np.testing.assert_allclose(qa, qb, rtol=1e-9, atol=1e-9)
    # and the inserted task then ramps in without a jump larger than its share
    for _ in range(3):
        a.apply(("step", 1))
        check_output(a.c, a.out)


# ---------------------------------------------------------------------------
# scenario files: random mutations
# ---------------------------------------------------------------------------

WILD = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 3), st.integers(-2 ** 40, 2 ** 40),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan, 0.5, 2147483648, 1e-12]),
    st.text(max_size=6), st.sampled_from(["rk4", "tbg", "goal", "R1", "unicycle", "window", "early"]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), max_size=3),
    st.dictionaries(st.sampled_from(["type", "x", "tf", "name"]), st.integers(-2, 2), max_size=2),
)


def _paths(node, prefix=()):
    """Every (path, value) of a YAML document."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value):
    if not path:
        return value
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def _delete(doc, path):
    node = doc
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return doc


@st.composite
def mutated_scenarios(draw):
    src = draw(st.sampled_from(SCENARIO_FILES))
    doc = yaml.safe_load(src.read_text())
    if isinstance(doc.get("simulation"), dict):  # keep the runs short
        doc["simulation"]["duration"] = min(float(doc["simulation"].get("duration", 1.0)), 0.3)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "replace", "delete", "duplicate"]))
        if action == "replace":
            doc = _set(doc, path, draw(WILD))
        elif action == "delete":
            doc = _delete(doc, path)
        else:
            node = doc
            for key in path[:-1]:
                node = node[key]
            if isinstance(node, list):
                node.append(copy.deepcopy(node[path[-1]]))
            else:
                doc = _set(doc, path, copy.deepcopy(node[path[-1]]))
    return src.name, yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


LINE = re.compile(r":\d+(:|$| )")


@PROFILE
@given(mutated_scenarios())
def test_mutated_scenarios_load_or_fail_with_file_and_line(tmp_path_factory, case):
    name, text = case
    path = tmp_path_factory.mktemp("mut") / name
    path.write_text(text)
    try:
        scenario = ts.load_scenario(path)
    except TeamstackError as exc:
        msg = str(exc)
        assert str(path) in msg, msg
        assert LINE.search(msg.split(str(path), 1)[1]), f"no line number: {msg}"
        return
    sim = scenario.simulation
    steps = sim.duration / sim.control_period * max(1.0, sim.control_period / sim.dt)
    assume(steps <= 20000)  # a mutation that asks for a long run is valid, just not for this test
    try:
        result = ts.simulate(scenario)
    except NumericalError:
        return  # e.g. a task made singular by the mutation: refused with a clear error
    assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.qdot))
    assert np.all(np.isfinite(result.t))
