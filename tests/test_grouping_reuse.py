"""The controller keeps last step's robot groups while nothing they depend on changed (the
layout, the limits, which entries are in the stack and in transition, pair rows): a
controller stepped through edits, windows and limit changes must command what a fresh
controller, given the same edits and stepped once at that time, commands."""

import numpy as np
import pytest

import teamstack as ts
from teamstack import _core

T, G = ts.tasks, ts.gains
N = 3


def _base():
    c = ts.Controller(N, transition_cap=6)
    for _ in range(3):
        c.add_level()
    c.add_task(T.Goal(0, (2.0, 1.0), name="goal_R1"), 1, gain=G.Constant(1.0))
    c.add_task(T.Goal(1, (-1.0, 2.0), name="goal_R2"), 2, gain=G.Constant(1.0))
    c.add_task(T.Circle(2, (0.0, 0.0), 1.5, name="circle_R3"), 2, gain=G.Constant(1.0))
    return c


# (time, edit): applied just before the step at that time
EDITS = [
    (0.5, lambda c: c.insert(T.Mean((0.3, 0.2), name="mean"), 3, 0.5, gain=G.Constant(1.0), duration=1.0)),
    (1.8, lambda c: c.remove("mean", 1.8, duration=0.5)),
    (2.0, lambda c: c.remove("circle_R3", 2.0, duration=0.3)),  # robot 3 leaves the stack
    (3.0, lambda c: c.set_limits(_core.RobotLimits(max_speed=0.2), robot=0)),
    (3.5, lambda c: c.insert(T.Obstacle(1, (-0.5, 1.4), 0.3, name="obstacle_R2"), 1, 3.5, barrier=1.0)),
    (4.2, lambda c: c.set_limits(_core.RobotLimits(max_speed=0.05), robot=1)),
    (4.6, lambda c: c.insert(T.Goal(2, (1.0, -1.0), name="goal_R3"), 3, 4.6, gain=G.Constant(1.0), duration=0.2,
                                 new_level=True)),
]
TIMES = np.round(np.arange(0.0, 5.01, 0.1), 10)


def _positions(k):
    """Positions that move from step to step (no closed loop: each step stands alone)."""
    base = np.array([[0.0, 0.0], [1.0, 0.5], [-0.5, 1.0]])
    return (base + 0.05 * k * np.array([[1.0, 0.2], [-0.3, 0.4], [0.2, -0.5]])).reshape(-1)


def _fresh(t):
    c = _base()
    for te, edit in EDITS:
        if te <= t:
            edit(c)
    return c


def test_continued_steps_match_fresh_controllers():
    c = _base()
    pending = list(EDITS)
    seen_groups = set()
    for k, t in enumerate(TIMES):
        while pending and pending[0][0] <= t:
            pending.pop(0)[1](c)
        q = _positions(k)
        got = np.asarray(c.step(t, q))
        ref_c = _fresh(t)
        want = np.asarray(ref_c.step(t, q))
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12, err_msg=f"t = {t}")
        d, dr = c.diagnostics, ref_c.diagnostics
        assert (d.groups, d.n_transition) == (dr.groups, dr.n_transition), f"t = {t}"
        seen_groups.add(d.groups)
    # the run went through one coupled group, then three, then two (robot 3 without a task)
    assert {1, 2, 3} <= seen_groups


def test_limits_set_between_steps_take_effect():
    c = _base()
    q = _positions(0)
    free = np.asarray(c.step(0.0, q))
    assert np.hypot(*free[0]) > 0.5  # the goal asks for more than the limit below
    c.set_limits(_core.RobotLimits(max_speed=0.2), robot=0)
    limited = np.asarray(c.step(0.1, q))
    assert np.hypot(*limited[0]) == pytest.approx(0.2, rel=1e-9)
    np.testing.assert_allclose(limited[1:], free[1:], rtol=1e-12, atol=1e-14)
