"""The typed simulation log and the per-task records of a result (docs/design.md#results).

The rejoin windows are checked against what the controller itself reported at each tick:
the gain alpha(t) it used must be the closed-form TBG of the recorded window (and not of the
configured one), and the window must start where the task's activation starts ramping back in.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import teamstack as ts
from teamstack import _core
from teamstack.errors import InvalidArgumentError
from teamstack.results import GainWindow, SimulationResult, TaskRecord, load_result
from teamstack.results.store import SUMMARY_FILE


@pytest.fixture(scope="module")
def exp1() -> tuple[ts.Scenario, SimulationResult]:
    scenario = ts.load_scenario("exp1")
    return scenario, ts.simulate(scenario)


def test_core_log_is_typed_and_read_only() -> None:
    ctrl = _core.Controller(1)
    ctrl.add_level()
    ctrl.add_task(_core.Goal(0, [1.0, 0.0], name="g"), 1, gain=_core.TBG(0.0, 2.0, 0.0, 0.01))
    log = _core._simulate(ctrl, [_core.RobotParams()], np.zeros((1, 3)), 1.0, 0.01, 0.05)
    assert isinstance(log, _core.SimulationLog)
    K = log.t.shape[0]
    assert K == 21
    assert log.q.shape == (K, 1, 2) and log.qdot.shape == (K, 1, 2) and log.pose.shape == (K, 1, 3)
    assert log.activation.shape == (K, 1) and log.alpha.shape == (K, 1) and log.error.shape == (K, 2)
    assert log.solve_count.shape == (K,) and log.saturated.shape == (K,)
    assert list(log.task_names) == ["g"] and list(log.task_dims) == [2]
    assert log.gain_windows == [[(0.0, 2.0, 0.0, 0.01)]]
    with pytest.raises(ValueError):
        log.t[0] = 1.0  # a view of the log, read-only
    t = log.t
    del log  # the arrays keep the log alive
    assert t[1] == pytest.approx(0.05)


def test_records_hold_the_scenario_tasks(exp1: tuple[ts.Scenario, SimulationResult]) -> None:
    scenario, result = exp1
    assert [r.name for r in result.tasks] == [t.name for t in scenario.tasks]
    for spec, rec in zip(scenario.tasks, result.tasks):
        assert isinstance(rec, TaskRecord)
        assert rec is result.task(spec.name)
        assert (rec.level, rec.kind, rec.robots) == (spec.level, spec.kind, tuple(spec.robots))
        assert rec.error.shape == (result.n_samples, rec.dim)
        assert rec.activation.shape == rec.gain.shape == (result.n_samples,)
        g = spec.gain
        if g.type == "tbg":
            assert g.t0 is not None and g.tf is not None
            assert rec.tbg == GainWindow(g.t0, g.tf, g.alpha0, g.delta)
            assert rec.gain_windows[0] == rec.tbg
        else:
            assert rec.tbg is None
    # the per-task views agree with the records
    i = result.task_names.index("circle_R1")
    np.testing.assert_array_equal(result.activation[:, i], result.task("circle_R1").activation)
    np.testing.assert_array_equal(result.task_error["circle_R1"], result.task("circle_R1").error)
    with pytest.raises(InvalidArgumentError, match="unknown task 'circle_R9'"):
        result.task("circle_R9")


def test_rejoin_windows_are_the_ones_the_controller_used(exp1: tuple[ts.Scenario, SimulationResult]) -> None:
    scenario, result = exp1
    t = result.t
    rejoined = 0
    yielding = [s.name for s in scenario.tasks if s.yield_to]
    assert yielding  # exp1 gives way on a circle task
    for name in yielding:
        rec = result.task(name)
        spec = next(s for s in scenario.tasks if s.name == name)
        assert rec.tbg is not None and spec.rejoin_time is not None
        later = rec.gain_windows[1:]
        rejoined += len(later)
        # each window runs until the next one starts (or the end of the run)
        ends = [w.t0 for w in later] + [np.inf]
        for w, end in zip(rec.gain_windows, ends):
            if w is not rec.gain_windows[0]:
                # a rejoin: rejoin_time long, alpha0 and delta of the configured gain kept
                assert w.tf - w.t0 == pytest.approx(spec.rejoin_time)
                assert (w.alpha0, w.delta) == (rec.tbg.alpha0, rec.tbg.delta)
                # it starts at the tick where the task starts ramping back in from 0
                k = int(np.argmin(np.abs(t - w.t0)))
                assert t[k] == pytest.approx(w.t0, abs=1e-9)
                assert rec.activation[k - 1] == 0.0 and rec.activation[k + 1] > 0.0
            # while the window is in use, the controller's alpha(t) is this window's TBG
            inside = (t >= w.t0) & (t < min(end, w.tf)) & (rec.activation > 0)
            assert inside.any()
            expected = np.asarray(_core.TBG(w.t0, w.tf, w.alpha0, w.delta).alpha(t[inside]))
            np.testing.assert_allclose(rec.gain[inside], expected, rtol=1e-12, atol=1e-12)
            if w is not rec.gain_windows[0]:
                configured = np.asarray(_core.TBG(*rec.tbg).alpha(t[inside]))
                assert np.max(np.abs(configured - expected)) > 1e-3
    assert rejoined >= 1  # exp1 has the H3 -> H4 rejoin
    for spec in scenario.tasks:  # a TBG task that never gives way keeps its configured window
        rec = result.task(spec.name)
        if not spec.yield_to and rec.tbg is not None:
            assert rec.gain_windows == (rec.tbg,), spec.name
    assert result.task("avoid_R1_R2").gain_windows == ()  # constant gain


def test_records_round_trip_through_save_and_load(exp1: tuple[ts.Scenario, SimulationResult],
                                                   tmp_path: Path) -> None:
    _, result = exp1
    back = load_result(result.save(tmp_path / "exp1"))
    assert len(back.tasks) == len(result.tasks)
    for a, b in zip(result.tasks, back.tasks):
        assert (a.name, a.level, a.kind, a.robots, a.tbg, a.gain_windows) == \
            (b.name, b.level, b.kind, b.robots, b.tbg, b.gain_windows)
        for field in ("error", "activation", "gain"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert back.summary == result.summary


def test_result_written_before_the_windows_loads(exp1: tuple[ts.Scenario, SimulationResult],
                                                 tmp_path: Path) -> None:
    _, result = exp1
    out = result.save(tmp_path / "old")
    path = out / SUMMARY_FILE
    doc = json.loads(path.read_text())
    del doc["meta"]["gain_windows"]  # what teamstack wrote before it logged the windows
    path.write_text(json.dumps(doc))
    old = load_result(out)
    for a, b in zip(result.tasks, old.tasks):
        assert b.tbg == a.tbg
        assert b.gain_windows == ((a.tbg,) if a.tbg is not None else ())
        np.testing.assert_array_equal(a.error, b.error)
    assert old.summary["tasks"] == result.summary["tasks"]


def test_records_or_fields_not_both() -> None:
    K = 3
    t = np.arange(K) * 0.1
    windows = (GainWindow(0.0, 1.0, 0.0, 0.01), GainWindow(0.1, 0.5, 0.0, 0.01))
    rec = TaskRecord("g", 1, "goal", ("R1",), np.ones((K, 2)), np.ones(K), np.full(K, 2.0), windows[0], windows)
    q = np.zeros((K, 1, 2))
    r = SimulationResult(t=t, q=q, qdot=q, robot_names=["R1"], tasks=[rec])
    fields = SimulationResult(t=t, q=q, qdot=q, robot_names=["R1"], task_names=["g"], task_levels=[1],
                              task_kinds=["goal"], task_robots=[["R1"]], task_error={"g": np.ones((K, 2))},
                              activation=np.ones((K, 1)), gain=np.full((K, 1), 2.0), tbg_t0=[0.0], tbg_tf=[1.0],
                              delta=[0.01], tbg_alpha0=[0.0], gain_windows=[rec.gain_windows])
    assert r.tasks[0].gain_windows == fields.tasks[0].gain_windows == rec.gain_windows
    assert r.summary == fields.summary
    with pytest.raises(InvalidArgumentError, match="not both"):
        SimulationResult(t=t, q=q, qdot=q, robot_names=["R1"], tasks=[rec], task_names=["g"])
    with pytest.raises(InvalidArgumentError, match="gain_windows: task 'g'"):
        SimulationResult(t=t, q=q, qdot=q, robot_names=["R1"], tasks=[
            TaskRecord("g", 1, "goal", ("R1",), np.ones((K, 2)), np.ones(K), np.ones(K), None,
                       (GainWindow(1.0, 0.5, 0.0, 0.01),))])
