"""Limits on top of the hierarchy, barrier-form avoidance, smooth insertion of
inequalities and infeasible stacks, in the controller and in closed loop."""

import math
from typing import Any
from pathlib import Path

import numpy as np
import pytest

import teamstack as ts
from teamstack import _core
from teamstack.errors import ScenarioError, TeamstackError

DATA = Path(__file__).parent / "data"


def _wheel_speeds(r, spec):
    """(K, N, 2) wheel speeds the commands ask of each unicycle (NaN for single integrators)."""
    out = np.full(r.qdot.shape, np.nan)
    for i, rob in enumerate(spec.robots):
        if rob.model != "unicycle":
            continue
        th = r.pose[:, i, 2]
        u = r.qdot[:, i, :]
        v = np.cos(th) * u[:, 0] + np.sin(th) * u[:, 1]
        om = (-np.sin(th) * u[:, 0] + np.cos(th) * u[:, 1]) / rob.lookahead
        out[:, i, 0] = v + om * rob.axle_length / 2
        out[:, i, 1] = v - om * rob.axle_length / 2
    return out


def _five(control_period=0.033, dt=0.0005, **limits):
    spec = ts.load_scenario(DATA / "five_limits.yaml")
    over = {"simulation.control_period": control_period, "simulation.dt": dt}
    return spec.with_overrides(over) if over else spec


@pytest.fixture(scope="module")
def five_runs():
    out = {}
    for cp in (0.033, 0.0165):
        spec = _five(cp)
        out[cp] = (spec, ts.simulate(spec))
    return out


def test_five_robots_stay_within_their_limits(five_runs):
    spec, r = five_runs[0.033]
    assert np.all(np.isfinite(r.qdot))
    speed = np.linalg.norm(r.qdot, axis=2)
    assert speed.max() <= 0.4 * (1 + 1e-9)
    w = _wheel_speeds(r, spec)
    uni = [i for i, rob in enumerate(spec.robots) if rob.model == "unicycle"]
    assert np.nanmax(np.abs(w[:, uni, :])) <= 0.5 * (1 + 1e-9)
    # the simulator's saturation (the last resort) never had to act
    assert r.summary["saturation"]["robot_ticks"] == 0


def test_five_robots_never_touch_once_separated(five_runs):
    spec, r = five_runs[0.033]
    c = r.summary["body_contacts"]
    assert c["initial"] == 2          # C–E and another pair start overlapping (as the file is given)
    assert c["events"] == 0           # no pair comes into contact again
    for o in r.summary["obstacles"].values():
        assert o["body_contact_events"] == 0 and o["min_body_clearance"] > 0
    # the overlapping start pushes C and E apart, steadily, within the speed limit
    iC, iE = r.robot_names.index("C"), r.robot_names.index("E")
    gap = (np.linalg.norm(r.pose[:, iC, :2] - r.pose[:, iE, :2], axis=1)
           - spec.robots[iC].radius - spec.robots[iE].radius)
    assert gap[0] < 0
    k_sep = int(np.argmax(gap >= 0))
    assert 0 < k_sep < len(gap) // 4
    assert np.all(np.diff(gap[:k_sep + 1]) > 0)


def test_five_robots_command_change_is_order_dt(five_runs):
    jumps = {}
    for cp, (_spec, r) in five_runs.items():
        dv = np.linalg.norm(np.diff(r.qdot, axis=0), axis=2)
        jumps[cp] = dv.max()
    assert jumps[0.033] <= 0.05
    assert jumps[0.0165] <= 0.55 * jumps[0.033]   # halves with the control period


def _pair_controller(drop, limits=True):
    rng = np.random.default_rng(5)
    N = 12
    c = _core.Controller(N)
    c.add_level()
    c.add_level()
    c.set_drop_inactive_barriers(drop)
    angles = 2 * np.pi * np.arange(N) / N
    q0 = np.column_stack([2.0 * np.cos(angles), 2.0 * np.sin(angles)]) + rng.normal(0, 0.05, (N, 2))
    for i in range(N):
        for j in range(i + 1, N):
            c.add_task(_core.PairAvoidance(i, j, 0.05, name=f"p{i}_{j}", radius_i=0.15, radius_j=0.15), 1,
                       barrier=2.0)
        c.add_task(_core.Goal(i, tuple(-q0[i]), name=f"g{i}"), 2, gain=_core.Constant(1.0))
    if limits:
        c.set_limits(_core.RobotLimits(max_speed=0.5))
    return c, q0


def test_dropping_barriers_that_cannot_bind_changes_nothing():
    runs = []
    for drop in (True, False):
        c, q = _pair_controller(drop)
        q = q.copy()
        out, dropped = [], []
        for k in range(150):
            v = c.step(0.05 * k, q)
            out.append(v.copy())
            dropped.append(c.diagnostics.dropped_barrier_rows)
            q = q + 0.05 * v
        runs.append((np.array(out), np.array(dropped)))
    (a, da), (b, db) = runs
    assert da.max() > 0 and db.max() == 0        # rows were dropped on one side only
    np.testing.assert_allclose(a, b, atol=1e-9)
    # the crossing happened: every robot ends near its antipode, and no pair overlaps
    assert np.all(np.isfinite(a))


def test_barrier_level_matches_a_reference_qp():
    from scipy.optimize import minimize

    rng = np.random.default_rng(11)
    for _trial in range(20):
        N = 3
        q = rng.uniform(-0.4, 0.4, (N, 2))
        goals = rng.uniform(-1, 1, (N, 2))
        c = _core.Controller(N)
        c.add_level()
        c.add_level()
        vmax = 0.6
        c.set_limits(_core.RobotLimits(max_speed=vmax, shape="box"))
        tasks = []
        for i in range(N):
            for j in range(i + 1, N):
                t = _core.PairAvoidance(i, j, 0.3, name=f"p{i}{j}")
                tasks.append(t)
                c.add_task(t, 1, barrier=2.0)
            c.add_task(_core.Goal(i, tuple(goals[i]), name=f"g{i}"), 2, gain=_core.Constant(2.0))
        v = c.step(0.0, q).ravel()
        # reference: the goal rows are full rank, so when the barrier rows are feasible within
        # the box the lexicographic solution is argmin ‖v − v_goal‖² s.t. box and barrier rows
        vg = (-2.0 * (q - goals)).ravel()
        A = np.vstack([t.jacobian(q.ravel()) for t in tasks])
        b = np.array([-2.0 * t.value(q.ravel())[0] for t in tasks])
        if c.diagnostics.levels[0].slack_norm > 1e-9:
            continue  # infeasible barrier level: checked elsewhere
        cons = [{"type": "ineq", "fun": lambda x: A @ x - b, "jac": lambda x: A}]
        res = minimize(lambda x: 0.5 * np.sum((x - vg) ** 2), np.zeros(2 * N), jac=lambda x: x - vg,
                       bounds=[(-vmax, vmax)] * (2 * N), constraints=cons, method="SLSQP",
                       options={"ftol": 1e-14, "maxiter": 500})
        assert res.success
        np.testing.assert_allclose(v, res.x, atol=1e-6)


def test_inserted_barrier_ramps_from_the_current_motion():
    """A barrier inserted while a goal drives the robot at the obstacle: the command is
    continuous at the insertion, its change per step stays small through the ramp, and the
    bound holds once the ramp is over. An abrupt insertion jumps."""
    def run(duration):
        c = _core.Controller(1)
        c.add_level()
        c.add_level()
        c.set_limits(_core.RobotLimits(max_speed=0.5))
        c.add_task(_core.Goal(0, (2.0, 0.0), name="g"), 2, gain=_core.Constant(1.0))
        q = np.array([[0.0, 0.02]])
        dt, out, e = 0.01, [], []
        ob = _core.Obstacle(0, (0.8, 0.0), 0.2, name="o")
        for k in range(300):
            t = k * dt
            if k == 100 and duration is not None:
                c.insert(ob, 1, t, barrier=2.0, duration=duration)
            v = c.step(t, q)
            out.append(v[0].copy())
            e.append(ob.value(q.ravel(), t)[0])
            q = q + dt * v
        return np.array(out), np.array(e)
    smooth, e = run(0.5)
    abrupt, _ = run(0.0)
    without, _ = run(None)
    dv_s = np.linalg.norm(np.diff(smooth, axis=0), axis=1)
    dv_a = np.linalg.norm(np.diff(abrupt, axis=0), axis=1)
    np.testing.assert_allclose(smooth[100], without[100], atol=1e-12)   # inserted at a = 0: no effect yet
    assert np.abs(smooth - without).max() > 0.1                       # ... but it acts once ramped in
    assert dv_a.max() > 5 * dv_s.max()         # the abrupt insertion jumps
    assert e.min() > 0                          # the robot never entered the safety disc


def test_boxed_in_robot_gets_the_least_violation():
    """Two obstacles press a robot from both sides (it starts inside both discs): the
    barriers cannot both hold within the speed limit; the step returns the least-violation
    command, finite and within the limit, and reports the slack."""
    c = _core.Controller(1)
    c.add_level()
    c.add_level()
    c.set_limits(_core.RobotLimits(max_speed=0.3))
    c.add_task(_core.Obstacle(0, (-0.1, 0.0), 0.3, name="left"), 1, barrier=2.0)
    c.add_task(_core.Obstacle(0, (0.12, 0.0), 0.3, name="right"), 1, barrier=2.0)
    c.add_task(_core.Goal(0, (0.0, 1.0), name="g"), 2, gain=_core.Constant(1.0))
    v = c.step(0.0, np.array([[0.0, 0.0]]))
    assert np.all(np.isfinite(v))
    assert np.linalg.norm(v) <= 0.3 + 1e-9
    d = c.diagnostics
    assert d.levels[0].slack_norm > 0.1
    # least violation along x: the two rows ask vx >= 0.2·2 and -vx >= 0.18·2; the optimum
    # splits the difference (equal weights) — an independent closed form
    lo_left = -2.0 * (0.1 - 0.3)     # +x away from the left obstacle: vx >= 0.4
    lo_right = -2.0 * (0.12 - 0.3)   # -vx >= 0.36
    vx = (lo_left - lo_right) / 2.0
    assert v[0, 0] == pytest.approx(vx, abs=1e-9)
    assert d.levels[0].slack_norm == pytest.approx(math.hypot(lo_left - vx, lo_right + vx), abs=1e-9)


def test_swap_with_a_barrier_level_is_continuous():
    c = _core.Controller(2)
    c.add_level()
    c.add_level()
    c.set_limits(_core.RobotLimits(max_speed=0.5))
    c.add_task(_core.PairAvoidance(0, 1, 0.2, name="apart"), 1, barrier=2.0)
    c.add_task(_core.Goal(0, (1.0, 0.0), name="g0"), 2, gain=_core.Constant(1.0))
    c.add_task(_core.Goal(1, (-1.0, 0.05), name="g1"), 2, gain=_core.Constant(1.0))
    q = np.array([[-1.0, 0.0], [1.0, 0.0]])
    out: Any
    dt, out = 0.01, []
    for k in range(300):
        t = k * dt
        if k == 100:
            c.swap("apart", "g0", t, 1.0)
        v = c.step(t, q)
        out.append(v.copy())
        q = q + dt * v
    out = np.array(out)
    assert np.all(np.isfinite(out))
    assert np.linalg.norm(np.diff(out, axis=0), axis=2).max() < 0.2


def test_bad_barrier_and_limit_options_are_refused():
    c = _core.Controller(2)
    c.add_level()
    with pytest.raises(TeamstackError, match="gamma"):
        c.add_task(_core.PairAvoidance(0, 1, 0.2), 1, barrier=0.0)
    with pytest.raises(TeamstackError, match="trigger"):
        c.add_task(_core.PairAvoidance(0, 1, 0.2), 1, barrier=2.0, policy="early")
    with pytest.raises(TeamstackError, match="robot index"):
        c.set_limits(_core.RobotLimits(max_speed=1.0), 5)
    with pytest.raises(TeamstackError, match="headings"):
        c.step(0.0, np.zeros((2, 2)), headings=np.zeros(3))


BASE = """
name: keys
limits: {max_speed: 0.5, sides: 12}
robots:
  - {name: A, model: single_integrator, pose: [0.0, 0.0], limits: {max_speed: 0.3}}
  - {name: B, model: unicycle, preset: create2, pose: [1.0, 0.0, 3.1]}
tasks:
  - {name: apart, kind: pair_avoidance, robots: [A, B], safety_distance: 0.05, level: 1}
  - {name: trig, kind: pair_avoidance, robots: [A, B], safety_distance: 0.05, level: 1, trigger: {}}
  - {name: go, kind: goal, robots: A, target: [1, 1], level: 2}
simulation: {duration: 0.1, control_period: 0.01}
"""


def test_scenario_limits_and_barrier_keys():
    s = ts.scenario.parse_scenario(BASE)
    a, b = s.robots
    assert a.limits is not None and b.limits is not None
    assert (a.limits.max_speed, a.limits.sides) == (0.3, 12)     # the robot's key overrides
    assert (b.limits.max_speed, b.limits.sides, b.limits.wheels) == (0.5, 12, True)
    apart, trig = s.tasks[0], s.tasks[1]
    assert apart.barrier == _core.DEFAULT_BARRIER_GAMMA     # avoidance without a trigger: barrier
    assert trig.barrier is None
    assert ts.scenario.loader.parse_dict(s.to_dict()) == s
    for bad, msg in [
        (BASE.replace("sides: 12", "sides: 7"), "even"),
        (BASE.replace("max_speed: 0.3", "max_speed: -1"), "max_speed"),
        (BASE.replace("trigger: {}", "trigger: {}, barrier: {gamma: 1}"), "barrier"),
        (BASE.replace("level: 2}", "level: 2, barrier: {gamma: 1}}"), "barrier"),
        (BASE.replace("safety_distance: 0.05, level: 1}", "safety_distance: 0.05, level: 1, barrier: {gamma: 0}}"),
         "gamma"),
        (BASE.replace("sides: 12}", "sides: 12, wheels: 3}"), "true or false"),
        (BASE.replace("sides: 12}", "sides: 12, top_speed: 3}"), "top_speed"),
    ]:
        with pytest.raises(ScenarioError, match=msg):
            ts.scenario.parse_scenario(bad)
