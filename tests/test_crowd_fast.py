"""The constrained path's block QP (cpp/src/controller_fast.cpp, docs/design.md#crowds):
a group whose stack is limits -> barrier levels -> one full-rank equality level of
single-robot tasks is solved as one strictly convex QP. It must give the lexicographic
solver's answer (an independent implementation, itself checked against scipy in
tests/test_inequality.py) to round-off, answer by the least-violation step with the
lexicographic solver's commands and per-level slacks when the limits and barriers cannot
all hold, and give the same answer whether the team is split into groups or not."""

from typing import Any

import numpy as np
import pytest

from teamstack import _core

CREATE = _core.RobotParams.preset("create2")
FR = CREATE.footprint_radius


def spread_crowd(rng, n, gap=0.62, side=None):
    """n robots uniformly in a square, centres at least `gap` apart (bodies 0.539 m)."""
    side = side or np.sqrt(n) * 0.75
    pts: list[Any] = []
    while len(pts) < n:
        c = rng.uniform(-side / 2, side / 2, 2)
        if all(np.hypot(*(c - p)) > gap for p in pts):
            pts.append(c)
    return np.array(pts)


def crowd_controller(q0, goals, limits, fast, split=True, goal_gain=1.0):
    n = len(q0)
    c = _core.Controller(n, split_groups=split)
    c.add_level()
    c.add_level()
    c.set_robot_model(CREATE)
    c.set_limits(limits)
    for i in range(n):
        for j in range(i + 1, n):
            c.add_task(_core.PairAvoidance(i, j, 0.05, name=f"p{i}_{j}", radius_i=FR, radius_j=FR), 1, barrier=2.0)
    for i in range(n):
        c.add_task(_core.Goal(i, tuple(goals[i]), name=f"g{i}"), 2, gain=_core.Constant(goal_gain))
    c.set_fast_constrained(fast)
    return c


def run(c, q, th, steps, dt=0.033):
    """Closed loop of single integrators at the controlled points (headings held)."""
    out = []
    for k in range(steps):
        u = c.step(k * dt, q, headings=th)
        out.append((u.copy(), c.diagnostics.fast_groups, c.diagnostics.fast_fallbacks))
        q = q + dt * u.reshape(-1, 2)
        th = th + 0.1 * dt
    return out


def lockstep(fast, lex, q0, goals, steps, dt=0.033):
    """Both controllers stepped at the same states, which follow the reference's (lex's)
    commands, headings along the motion: per step (k, fast's command, lex's command); the
    diagnostics of both are those of step k while the caller holds it."""
    q = q0.copy()
    th = np.arctan2(goals[:, 1] - q0[:, 1], goals[:, 0] - q0[:, 0])
    for k in range(steps):
        u = fast.step(dt * k, q, headings=th)
        r = lex.step(dt * k, q, headings=th)
        yield k, u, r
        v = r.reshape(-1, 2)
        q = q + dt * v
        moving = np.linalg.norm(v, axis=1) > 1e-3
        th = np.where(moving, np.arctan2(v[:, 1], v[:, 0]), th)


LIMITS = {
    "wheels+accel": lambda: _core.RobotLimits(max_acceleration=1.0),
    "speed polygon": lambda: _core.RobotLimits(max_speed=0.35),
    "box+accel": lambda: _core.RobotLimits(max_speed=0.3, max_acceleration=2.0, shape="box"),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("limits", sorted(LIMITS))
def test_block_qp_equals_lexicographic_solver_on_random_crowds(seed, limits):
    rng = np.random.default_rng(seed)
    n = 10
    q0 = spread_crowd(rng, n)
    goals = -q0 + rng.normal(0, 0.3, q0.shape)   # everyone crosses the middle: the barriers bind
    th = rng.uniform(-np.pi, np.pi, n)
    fast = run(crowd_controller(q0, goals, LIMITS[limits](), True), q0, th, 60)
    lex = run(crowd_controller(q0, goals, LIMITS[limits](), False), q0, th, 60)
    worst = max(np.abs(a[0] - b[0]).max() for a, b in zip(fast, lex))
    assert worst <= 1e-9 * max(1.0, max(np.abs(b[0]).max() for b in lex))
    assert all(f[1] >= 1 for f in fast)          # the block QP did solve every step
    assert sum(f[2] for f in fast) == 0          # and never fell back
    assert all(b[1] == 0 for b in lex)           # the reference did not use it


def same_slacks(a, b, tol=1e-9):
    """Per-level slack and residual of two controllers' last steps agree (limits, then levels)."""
    da, db = a.diagnostics, b.diagnostics
    pairs = [(x.slack_norm, y.slack_norm) for x, y in zip(da.limit_levels, db.limit_levels)]
    pairs += [(x.slack_norm, y.slack_norm) for x, y in zip(da.levels, db.levels)]
    pairs += [(x.residual, y.residual) for x, y in zip(da.levels, db.levels)]
    assert all(np.isfinite(x) and abs(x - y) <= tol * max(1.0, abs(y)) for x, y in pairs), pairs


def test_least_violation_step_answers_when_the_barriers_cannot_hold():
    # two robots start overlapping and are pushed together by their goals: the barrier needs
    # a separation speed beyond the speed limits, the block QP finds no common point
    q0 = np.array([[0.0, 0.0], [0.3, 0.0]])
    goals = np.array([[2.0, 0.0], [-2.0, 0.0]])
    th = np.array([0.0, np.pi])
    c = crowd_controller(q0, goals, _core.RobotLimits(max_speed=0.3), True)
    ref = crowd_controller(q0, goals, _core.RobotLimits(max_speed=0.3), False)
    u = c.step(0.0, q0, headings=th)
    r = ref.step(0.0, q0, headings=th)
    d = c.diagnostics
    assert (d.least_violation, d.fast_groups, d.fast_fallbacks) == (1, 1, 0), d.fast_fallback_reason
    assert ref.diagnostics.fast_groups == 0 and ref.diagnostics.least_violation == 0
    assert d.levels[0].slack_norm > 1e-3               # the least violation is reported
    same_slacks(c, ref)
    np.testing.assert_allclose(u, r, atol=1e-9)
    assert np.all(np.isfinite(u)) and np.abs(u).max() <= 0.3 * (1 + 1e-9)


def test_fast_least_violation_off_falls_back():
    q0 = np.array([[0.0, 0.0], [0.3, 0.0]])
    goals = np.array([[2.0, 0.0], [-2.0, 0.0]])
    th = np.array([0.0, np.pi])
    c = crowd_controller(q0, goals, _core.RobotLimits(max_speed=0.3), True)
    c.set_fast_least_violation(False)
    c.step(0.0, q0, headings=th)
    assert c.diagnostics.fast_fallbacks == 1 and c.diagnostics.least_violation == 0
    assert "cannot all hold" in c.diagnostics.fast_fallback_reason


def ring_closing(n, radius):
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([radius * np.cos(a), radius * np.sin(a)])


@pytest.mark.parametrize("case", ["closing ring", "boxed in"])
def test_least_violation_step_equals_lexicographic_solver(case):
    # robots driven into each other at full speed under wheel and acceleration limits (they
    # cannot stop in time: the acceleration rows and barriers cannot all hold), or a robot
    # boxed in by four overlapping neighbours pushed onto it; both controllers see the
    # reference's trajectory
    if case == "closing ring":
        q0 = ring_closing(8, 1.5)
        goals = -3 * q0
    else:
        q0 = np.vstack([[0.0, 0.0], ring_closing(4, 2 * FR - 0.35)])
        goals = np.vstack([[1.0, 0.5], np.zeros((4, 2))])
    lim = _core.RobotLimits(max_acceleration=0.5)
    fast = crowd_controller(q0, goals, lim, True, goal_gain=5.0)
    lex = crowd_controller(q0, goals, lim, False, goal_gain=5.0)
    worst, least, fell_back, slack = 0.0, 0, 0, 0.0
    for _, u, r in lockstep(fast, lex, q0, goals, 38):
        least += fast.diagnostics.least_violation
        fell_back += fast.diagnostics.fast_fallbacks
        assert np.all(np.isfinite(u))
        worst = max(worst, float(np.abs(u - r).max()))
        same_slacks(fast, lex)
        slack = max(slack, fast.diagnostics.levels[0].slack_norm, fast.diagnostics.limit_levels[1].slack_norm)
    assert least >= 1 and fell_back == 0, (least, fell_back)
    assert slack > 1e-3
    assert worst <= 1e-9


def test_split_groups_equal_one_team_wide_solve():
    # a spread-out crowd: most pairs cannot bind, the team splits into many groups
    rng = np.random.default_rng(7)
    n = 16
    q0 = spread_crowd(rng, n, gap=1.0, side=8.0)
    goals = q0 + rng.normal(0, 1.0, q0.shape)
    th = rng.uniform(-np.pi, np.pi, n)
    lim = _core.RobotLimits(max_acceleration=1.0)
    split = run(crowd_controller(q0, goals, lim, True, split=True), q0, th, 40)
    whole = run(crowd_controller(q0, goals, lim, False, split=False), q0, th, 40)
    for a, b in zip(split, whole):
        np.testing.assert_allclose(a[0], b[0], atol=1e-10)
    assert max(a[1] for a in split) > 1     # several groups, each one block QP


def pair_set_controller(q0, goals, limits, *, per_pair=False, drop=True, fast=True):
    n = len(q0)
    c = _core.Controller(n)
    c.add_level()
    c.add_level()
    c.set_robot_model(CREATE)
    c.set_limits(limits)
    if per_pair:
        for i in range(n):
            for j in range(i + 1, n):
                c.add_task(_core.PairAvoidance(i, j, 0.05, name=f"p{i}_{j}", radius_i=FR, radius_j=FR), 1,
                           barrier=2.0)
    else:
        c.add_task(_core.PairAvoidanceSet(None, 0.05, [FR], name="apart"), 1, barrier=2.0)
    for i in range(n):
        c.add_task(_core.Goal(i, tuple(goals[i]), name=f"g{i}"), 2, gain=_core.Constant(1.0))
    c.set_drop_inactive_barriers(drop)
    c.set_fast_constrained(fast)
    return c


@pytest.mark.parametrize("seed", [3, 4])
def test_pair_set_equals_one_task_per_pair_pruned_or_not(seed):
    rng = np.random.default_rng(seed)
    n = 14
    q0 = spread_crowd(rng, n)
    goals = -q0 + rng.normal(0, 0.3, q0.shape)
    th = rng.uniform(-np.pi, np.pi, n)
    lim = _core.RobotLimits(max_acceleration=1.0)
    runs = {
        "set": run(pair_set_controller(q0, goals, lim), q0, th, 60),
        "pairs": run(pair_set_controller(q0, goals, lim, per_pair=True), q0, th, 60),
        "set, every row": run(pair_set_controller(q0, goals, lim, drop=False), q0, th, 60),
        "set, lexicographic": run(pair_set_controller(q0, goals, lim, fast=False), q0, th, 60),
    }
    ref = runs.pop("set")
    for name, other in runs.items():
        worst = max(np.abs(a[0] - b[0]).max() for a, b in zip(ref, other))
        assert worst <= 1e-12, name


def test_pair_set_rows_are_the_pairs_that_can_bind():
    # kept rows counted against a brute-force evaluation of the pruning test over all pairs
    rng = np.random.default_rng(11)
    n = 60
    q = spread_crowd(rng, n, gap=0.6, side=9.0)
    th = rng.uniform(-np.pi, np.pi, n)
    c = pair_set_controller(q, q + 1.0, _core.RobotLimits())
    c.step(0.0, q, headings=th)
    s = CREATE.max_point_speed                 # every robot's speed bound (wheel rows)
    d = np.linalg.norm(q[:, None] - q[None], axis=2)
    e = d - 2 * FR - 0.05
    iu = np.triu_indices(n, 1)
    can_bind = ~(-2.0 * e[iu] <= -2 * s * (1 + 1e-9) - 1e-12)
    assert 0 < can_bind.sum() < len(iu[0])
    assert c.diagnostics.barrier_rows == can_bind.sum()
    assert c.diagnostics.dropped_barrier_rows == len(iu[0]) - can_bind.sum()
    # its value: the smallest pair error
    assert c.error("apart")[0] == pytest.approx(e[iu].min(), abs=1e-12)
    assert _core.PairAvoidanceSet(None, 0.05, [FR]).value(q.ravel(), 0.0)[0] == pytest.approx(e[iu].min(), abs=1e-12)


def test_pair_set_needs_the_barrier_form():
    from teamstack.errors import TeamstackError
    c = _core.Controller(3)
    c.add_level()
    with pytest.raises(TeamstackError, match="barrier form only"):
        c.add_task(_core.PairAvoidanceSet(None, 0.05, name="apart"), 1)
    with pytest.raises(TeamstackError, match="radii"):
        _core.PairAvoidanceSet([0, 1, 2], 0.05, [0.1, 0.2])


def dense_disc(rng, n, gap=0.9):
    """n points in a disc at neighbour spacing `gap` (the crowded middle), centres > 0.6 m apart."""
    radius = gap * np.sqrt(n) / 2
    pts: list[Any] = []
    while len(pts) < n:
        c = rng.uniform(-radius, radius, 2)
        if c @ c <= radius * radius and all(np.hypot(*(c - p)) > 0.6 for p in pts):
            pts.append(c)
    return np.array(pts)


def test_block_qp_equals_lexicographic_solver_in_a_dense_jam():
    # everyone crosses a packed disc to the antipode under wheel and acceleration limits: the
    # solution is a vertex (as many active rows as velocities) whose rows change every step, the
    # case the block QP's exchanges and factor updates exist for (docs/design.md#crowds)
    rng = np.random.default_rng(11)
    n = 24
    q0 = dense_disc(rng, n)
    goals = -q0
    lim = _core.RobotLimits(max_acceleration=1.0)
    fast = pair_set_controller(q0, goals, lim, fast=True)
    lex = pair_set_controller(q0, goals, lim, fast=False)
    worst, solved, fell_back = 0.0, 0, 0
    for _, u, r in lockstep(fast, lex, q0, goals, 70):  # both follow the reference's trajectory
        solved += fast.diagnostics.fast_groups
        fell_back += fast.diagnostics.fast_fallbacks
        worst = max(worst, float(np.abs(u - r).max()))
    assert fell_back == 0 and solved >= 70
    assert worst <= 1e-9


@pytest.mark.parametrize("n, jam", [(16, (82, 83)), (32, (82,))])
def test_least_violation_step_through_the_antipodal_ring_jam(n, jam):
    # the bundled antipodal crowd (scripts/make_crowd.py's ring, one pair set, Create wheel and
    # acceleration limits): the robots meet in the middle where the acceleration rows and the
    # barriers cannot all hold; the least-violation step (its proximal steps on the block QP with
    # soft rows) against the lexicographic solver (fast path off) in every step up to the jam and
    # through it, commands and per-level slacks
    radius = max(1.5, round(0.9 * n / (2 * np.pi), 3))
    q0 = ring_closing(n, radius)
    goals = -q0
    lim = _core.RobotLimits(max_acceleration=1.0)
    fast = pair_set_controller(q0, goals, lim, fast=True)
    lex = pair_set_controller(q0, goals, lim, fast=False)
    worst, least, fell_back, slack = 0.0, [], 0, 0.0
    for k, u, r in lockstep(fast, lex, q0, goals, max(jam) + 4):
        d = fast.diagnostics
        if d.least_violation:
            least.append(k)
            slack = max(slack, d.levels[0].slack_norm, d.limit_levels[1].slack_norm)
        fell_back += d.fast_fallbacks
        assert lex.diagnostics.fast_groups == 0
        assert np.all(np.isfinite(u))
        worst = max(worst, float(np.abs(u - r).max()))
        same_slacks(fast, lex)
    assert tuple(least) == jam and fell_back == 0, (least, fell_back)
    assert slack > 1e-5                              # the jam's least violation is not zero
    assert worst <= 1e-9


def test_least_violation_step_through_the_ring_of_24():
    # the ring of the test above at N = 24: at step 150 the block QP stops on a degenerate
    # vertex of the jam ("dependent active rows": active rows it finds dependent, not a dual
    # ray); the least-violation step answers there too, as on a ray, and equals the
    # lexicographic solver. Lockstep through step 150. From step 151 on the two differ by
    # about 1e-5: there the relaxed barrier rows meet on a thin face, and the lexicographic
    # solver's point is off its own barrier level's optimum by about 1e-10 (residual above its
    # slack) and its acceleration rows by 4e-11, while the least-violation answer holds both
    # (bench/README.md, "The ring through its jam"). Then the controller on its own closed
    # loop through and past the jam: no fallback, finite commands within the wheel rows' speed
    # bound (the controlled point's largest speed, cpp/src/limits.cpp's speed_bound).
    n = 24
    radius = round(0.9 * n / (2 * np.pi), 3)
    q0 = ring_closing(n, radius)
    goals = -q0
    lim = _core.RobotLimits(max_acceleration=1.0)
    fast = pair_set_controller(q0, goals, lim, fast=True)
    lex = pair_set_controller(q0, goals, lim, fast=False)
    worst, least, fell_back = 0.0, [], 0
    for k, u, r in lockstep(fast, lex, q0, goals, 151):
        d = fast.diagnostics
        if d.least_violation:
            least.append(k)
        fell_back += d.fast_fallbacks
        assert np.all(np.isfinite(u))
        worst = max(worst, float(np.abs(u - r).max()))
        same_slacks(fast, lex)
    assert 150 in least and fell_back == 0, (least, fell_back)
    assert worst <= 1e-9
    alone = pair_set_controller(q0, goals, lim, fast=True)
    q = q0.copy()
    th = np.arctan2(goals[:, 1] - q[:, 1], goals[:, 0] - q[:, 0])
    least, fell_back = [], 0
    for k in range(260):
        u = alone.step(0.033 * k, q, headings=th).reshape(-1, 2)
        d = alone.diagnostics
        fell_back += d.fast_fallbacks
        if d.least_violation:
            least.append(k)
        assert np.all(np.isfinite(u)), k
        assert np.linalg.norm(u, axis=1).max() <= CREATE.max_point_speed * (1 + 1e-9), k
        q = q + 0.033 * u
        moving = np.linalg.norm(u, axis=1) > 1e-3
        th = np.where(moving, np.arctan2(u[:, 1], u[:, 0]), th)
    assert fell_back == 0 and len(least) >= 2, (least, fell_back)
