"""The online controller (docs/design.md#gains, #transitions, #switching, paper Sec. IV, eqs. 30-38).

The transition math is checked against an independent reference written here:

- ``hierarchy_ref``: the strict hierarchy of eqs. 7-9 with an explicit
  orthonormal null-space basis from a numpy SVD (Z_k = Z_{k-1} V_k[:, rank:]),
  the level step Z V_r Σ_r^{-1} U_rᵀ b (undamped) or Z J̃ᵀ(J̃J̃ᵀ + λ²I)^{-1} b
  (damped, J̃ = J Z);
- ``transition_ref``: the recursive restricted solve of docs/design.md#transitions,
  S(T) = hierarchy of the tasks in T with ė'_k(T) = a_k ė*_k + (1 − a_k) J_k S(T∖{k})
  (the "+" sign), memoised over subsets, S(∅) = 0.

Intermediate activations are produced the way a user would: tasks are inserted
(or removed) with a cosine ramp of duration D at t0, and the controller is
stepped at a chosen time t, where a(t) = ½(1 − cos(π(t − t0)/D)) (insertion)
or 1 − that (removal).

Closed-loop runs integrate the single-integrator team q̇ = u with explicit
Euler at the controller's rate.
"""

from __future__ import annotations

import math
import time
from typing import Any, Dict, Tuple

import numpy as np
import pytest

from conftest import hierarchy_ref  # the shared numpy reference of the strict hierarchy
import teamstack as ts
from teamstack import tasks as T
from teamstack.gains import TBG, Constant, Gain

TOL = 1e-9


# ---------------------------------------------------------------------------
# independent reference
# ---------------------------------------------------------------------------


class RefTask:
    """A task as the reference sees it, evaluated at (q, t)."""

    def __init__(self, task, level, a, gain, q, t):
        self.name = task.name
        self.robots = task.robots
        self.level = level
        self.a = float(a)
        self.J = np.asarray(task.jacobian(q, t))
        e = np.asarray(task.value(q, t))
        self.rate = -gain.alpha(t) * e - np.asarray(task.time_derivative(q, t))


def _with_a(tk, a):
    """A copy of a RefTask at another activation."""
    out = object.__new__(RefTask)
    out.__dict__.update(tk.__dict__)
    out.a = a
    return out


def transition_ref(tasks, n, damping=None):
    """q̇ = S(T) for the tasks with a > 0, by the recursive definition of docs/design.md#transitions.

    Returns (q̇, number of distinct subsets solved)."""
    damping = damping or {}
    present = frozenset(i for i, tk in enumerate(tasks) if tk.a > 0.0)
    memo: dict[frozenset[int], np.ndarray] = {}

    def S(Tset):
        if Tset in memo:
            return memo[Tset]
        if not Tset:
            memo[Tset] = np.zeros(n)
            return memo[Tset]
        levels = []
        for lev in sorted({tasks[k].level for k in Tset}):
            ks = sorted(k for k in Tset if tasks[k].level == lev)
            J = np.vstack([tasks[k].J for k in ks])
            d = []
            for k in ks:
                tk = tasks[k]
                if tk.a < 1.0:
                    d.append(tk.a * tk.rate + (1.0 - tk.a) * tk.J @ S(Tset - {k}))
                else:
                    d.append(tk.rate)
            levels.append((J, np.concatenate(d), damping.get(lev, 0.0)))
        memo[Tset] = hierarchy_ref(levels, n)
        return memo[Tset]

    return S(present), len(memo)


def cosine(t, t0, D):
    s = min(max((t - t0) / D, 0.0), 1.0)
    return 0.5 * (1.0 - math.cos(math.pi * s))


def start_for(a, t, D):
    """Insertion time t0 such that a cosine ramp of duration D is at a at time t."""
    return t - D * math.acos(1.0 - 2.0 * a) / math.pi


def plain_levels(tasks, q, t):
    """Stack fully active tasks into teamstack.Level objects (level -> rows)."""
    by_level: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for task, level, gain in tasks:
        J = np.asarray(task.jacobian(q, t))
        rate = -gain.alpha(t) * np.asarray(task.value(q, t)) - np.asarray(task.time_derivative(q, t))
        by_level.setdefault(level, []).append((J, rate))
    out = []
    for level in sorted(by_level):
        J = np.vstack([j for j, _ in by_level[level]])
        r = np.concatenate([r for _, r in by_level[level]])
        out.append(ts.Level(J, r))
    return out


# ---------------------------------------------------------------------------
# shared fixtures
# ---------------------------------------------------------------------------

Q3 = np.array([[-1.9, 0.35], [0.4, 2.1], [1.2, -1.6]])
CENTER = np.array([0.1, -0.05])
RADIUS = 1.5
OBST = np.array([-1.4, 0.9])


def obstacle(name="obs0"):
    return T.Obstacle(0, OBST, 0.3, name=name)


def circle(i):
    return T.Circle(i, CENTER, RADIUS, name=f"circle{i}")


GOAL_TARGETS = np.array([[-1.0, 1.2], [1.4, 0.7], [-0.2, -1.5]])


def goal(i):
    return T.Goal(i, GOAL_TARGETS[i], name=f"goal{i}")


# ---------------------------------------------------------------------------
# transition math against the reference
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("damped", [False, True])
def test_intermediate_activations_match_reference(damped):
    """Four tasks in transition on three levels (a pair task inserted on the top
    level, a circle and a goal inserted, a goal being removed) among fully active
    ones, undamped and with a damped bottom level."""
    t = 3.0
    lam2 = 0.05 if damped else 0.0
    c = ts.Controller(3)
    c.add_level()
    c.add_level()
    c.add_level(damping=lam2)
    active = [
        (obstacle(), 1, Constant(1.3)),
        (circle(0), 2, Constant(0.7)),
        (circle(2), 2, Constant(0.9)),
        (goal(0), 3, Constant(0.5)),
        (goal(2), 3, Constant(1.1)),  # removed below
    ]
    for task, level, gain in active:
        c.add_task(task, level, gain=gain)
    # (task, level, gain, a at t, duration)
    inserted = [
        (T.PairAvoidance(1, 2, 0.4, name="pair12"), 1, Constant(0.8), 0.8, 1.5),
        (circle(1), 2, Constant(0.6), 0.3, 1.0),
        (goal(1), 3, Constant(0.4), 0.6, 2.0),
    ]
    for task, level, gain, a, D in inserted:
        c.insert(task, level, start_for(a, t, D), gain=gain, duration=D)
    a_removed, D_removed = 0.45, 1.2
    c.remove("goal2", start_for(1.0 - a_removed, t, D_removed), duration=D_removed)

    qdot = c.step(t, Q3).ravel()

    ref_tasks = [RefTask(task, level, 1.0, gain, Q3, t) for task, level, gain in active[:-1]]
    task, level, gain = active[-1]
    ref_tasks.append(RefTask(task, level, a_removed, gain, Q3, t))
    ref_tasks += [RefTask(task, level, a, gain, Q3, t) for task, level, gain, a, _ in inserted]
    ref, n_subsets = transition_ref(ref_tasks, 6, damping={3: lam2})

    assert c.diagnostics.n_transition == 4
    assert c.diagnostics.restricted_solves == 2**4 - 1
    assert n_subsets == 2**4  # the reference touched every W ⊆ U (A nonempty)
    acts = {s.name: s.activation for s in c.status()}
    assert acts["goal2"] == pytest.approx(a_removed, abs=1e-12)
    assert acts["circle1"] == pytest.approx(0.3, abs=1e-12)
    np.testing.assert_allclose(qdot, ref, rtol=0, atol=TOL)
    # the transition actually matters: the plain hierarchy with everything at a = 1 differs
    plain = transition_ref([_with_a(tk, 1.0) for tk in ref_tasks], 6, damping={3: lam2})[0]
    assert np.linalg.norm(plain - ref) > 1e-3



def full_rank_stack(c, with_goal_a=None, t=2.0, D=1.0):
    """obstacle R0 (1 row) > goal R1 (2 rows, optional, in transition) > circles (3 rows):
    6 independent rows for n = 6, so every level is feasible."""
    c.add_level()
    c.add_level()
    c.add_level()
    c.add_task(obstacle(), 1, gain=Constant(1.0))
    for i in range(3):
        c.add_task(circle(i), 3, gain=Constant(0.8))
    if with_goal_a is not None:
        c.insert(goal(1), 2, start_for(with_goal_a, t, D), gain=Constant(0.9), duration=D)


def test_task_at_zero_plus_changes_nothing():
    """a = 1e-9 on the middle level: q̇ equals the solution without the task (the "+"
    sign of docs/design.md#transitions; with eq. 38's "−" the task would pull by −J S)."""
    t, a = 2.0, 1e-9
    c = ts.Controller(3)
    full_rank_stack(c, with_goal_a=a, t=t)
    qdot = c.step(t, Q3).ravel()
    st = {s.name: s for s in c.status()}
    assert 0.0 < st["goal1"].activation < 2e-9
    assert c.diagnostics.n_transition == 1

    without = ts.Controller(3)
    full_rank_stack(without)
    q_without = without.step(t, Q3).ravel()
    stack = [(obstacle(), 0, Constant(1.0))] + [(circle(i), 2, Constant(0.8)) for i in range(3)]
    q_plain = ts.solve_hierarchy(plain_levels(stack, Q3, t)).qdot

    # the goal's own request differs from the rest's motion by an O(1) amount ...
    goal_rate = -0.9 * goal(1).value(Q3, t)
    J_goal = goal(1).jacobian(Q3, t)
    scale = np.linalg.norm(goal_rate - J_goal @ q_without)
    assert scale > 0.1
    # ... yet at a = 1e-9 the task changes q̇ only by O(a·scale)
    np.testing.assert_allclose(q_without, q_plain, rtol=0, atol=1e-12)
    assert np.linalg.norm(qdot - q_without) <= 1e-12 + 10 * a * scale
    # the reference agrees, and with the "−" sign it would not
    ref_tasks = [RefTask(obstacle(), 0, 1.0, Constant(1.0), Q3, t)]
    ref_tasks += [RefTask(circle(i), 2, 1.0, Constant(0.8), Q3, t) for i in range(3)]
    ref_tasks.append(RefTask(goal(1), 1, st["goal1"].activation, Constant(0.9), Q3, t))
    np.testing.assert_allclose(qdot, transition_ref(ref_tasks, 6)[0], rtol=0, atol=TOL)
    levels_minus = [ts.Level(obstacle().jacobian(Q3, t), -obstacle().value(Q3, t)),
                    ts.Level(J_goal, -J_goal @ q_without),
                    plain_levels([(circle(i), 2, Constant(0.8)) for i in range(3)], Q3, t)[0]]
    assert np.linalg.norm(ts.solve_hierarchy(levels_minus).qdot - q_without) > 0.1


def test_qdot_continuous_and_linear_in_activation_near_zero():
    t, D = 2.0, 1.0
    without = ts.Controller(3)
    full_rank_stack(without)
    q0 = without.step(t, Q3).ravel()

    def qdot_at(a):
        c = ts.Controller(3)
        full_rank_stack(c, with_goal_a=a, t=t, D=D)
        return c.step(t, Q3).ravel()

    # derivative at 0+: (q̇(a) − q̇(0))/a converges (Lipschitz, no jump at a = 0)
    slopes = [(qdot_at(a) - q0) / a for a in (1e-6, 1e-5, 1e-4)]
    scale = float(np.linalg.norm(slopes[0]))
    assert np.linalg.norm(slopes[0]) > 1e-3
    np.testing.assert_allclose(slopes[0], slopes[1], rtol=0, atol=1e-3 * scale)
    np.testing.assert_allclose(slopes[1], slopes[2], rtol=0, atol=1e-2 * scale)

    # over the whole ramp: the largest change between neighbouring activations halves
    # when the grid is refined (no jump anywhere in (0, 1)), and every sample matches
    # the reference
    def max_jump(k):
        grid = np.linspace(1e-9, 1 - 1e-9, k)
        qs = np.array([qdot_at(a) for a in grid])
        return float(np.max(np.linalg.norm(np.diff(qs, axis=0), axis=1))), grid, qs

    j1, grid, qs = max_jump(41)
    j2, _, _ = max_jump(81)
    assert 0.35 < j2 / j1 < 0.65
    for a, q in zip(grid[::8], qs[::8]):
        ref_tasks = [RefTask(obstacle(), 0, 1.0, Constant(1.0), Q3, t)]
        ref_tasks += [RefTask(circle(i), 2, 1.0, Constant(0.8), Q3, t) for i in range(3)]
        a_lib = cosine(t, start_for(a, t, D), D)
        ref_tasks.append(RefTask(goal(1), 1, a_lib, Constant(0.9), Q3, t))
        np.testing.assert_allclose(q, transition_ref(ref_tasks, 6)[0], rtol=0, atol=TOL)


def test_fully_active_equals_plain_hierarchy():
    """After the ramp (a = 1) the controller is the plain hierarchy of eqs. 7-9."""
    t0, D = 1.0, 0.5
    c = ts.Controller(3)
    c.add_level()
    c.add_level()
    c.add_level()
    c.add_task(obstacle(), 1, gain=Constant(1.3))
    for i in range(3):
        c.add_task(circle(i), 2, gain=Constant(0.7))
    g = TBG(0.0, 4.0, alpha0=0.1, delta=0.02)
    for i in range(3):
        c.insert(goal(i), 3, t0, gain=g, duration=D)
    t = 2.0
    qdot = c.step(t, Q3).ravel()
    assert c.diagnostics.n_transition == 0
    assert all(s.activation == 1.0 for s in c.status())
    stack: list[tuple[Any, int, Gain]] = [(obstacle(), 0, Constant(1.3))]
    stack += [(circle(i), 1, Constant(0.7)) for i in range(3)]
    stack += [(goal(i), 2, g) for i in range(3)]
    res = ts.solve_hierarchy(plain_levels(stack, Q3, t))
    np.testing.assert_allclose(qdot, res.qdot, rtol=0, atol=1e-12)
    ref = transition_ref([RefTask(tk, lv, 1.0, gn, Q3, t) for tk, lv, gn in stack], 6)[0]
    np.testing.assert_allclose(qdot, ref, rtol=0, atol=TOL)
    for k in range(3):
        assert c.diagnostics.levels[k].rank == res.levels[k].rank
        assert c.diagnostics.levels[k].residual == pytest.approx(res.levels[k].residual, abs=1e-10)


# ---------------------------------------------------------------------------
# cost structure: 2^n_tr − 1 restricted solves, shared prefixes
# ---------------------------------------------------------------------------

# candidates for tasks in transition, in order: (factory, level)
POOL_BOTTOM = [
    (lambda: goal(0), 3),
    (lambda: goal(1), 3),
    (lambda: goal(2), 3),
    (lambda: T.Mean((0.2, 0.1), name="mean"), 4),
    (lambda: T.Variance((1.0, 0.8), name="var"), 4),
    (lambda: T.PairAvoidance(0, 1, 0.5, name="pair01"), 4),
]
POOL_SPREAD = [
    (lambda: T.PairAvoidance(1, 2, 0.4, name="pair12"), 1),
    (lambda: goal(1), 3),
    (lambda: circle(2), 2),
    (lambda: T.Mean((0.2, 0.1), name="mean"), 4),
    (lambda: goal(0), 3),
    (lambda: T.Variance((1.0, 0.8), name="var"), 4),
]


def transition_stack(n_tr, pool, t=5.0, split_groups=False):
    c = ts.Controller(3, split_groups=split_groups)
    for _ in range(4):
        c.add_level()
    base = [(obstacle(), 1, Constant(1.0)), (circle(0), 2, Constant(0.8)), (circle(1), 2, Constant(0.6))]
    for task, level, gain in base:
        c.add_task(task, level, gain=gain)
    rng = np.random.default_rng(n_tr)
    ref_tasks = [RefTask(task, level, 1.0, gain, Q3, t) for task, level, gain in base]
    for make, level in pool[:n_tr]:
        a = float(rng.uniform(0.1, 0.9))
        D = float(rng.uniform(0.5, 2.0))
        gain = Constant(float(rng.uniform(0.3, 1.5)))
        t0 = start_for(a, t, D)
        c.insert(make(), level, t0, gain=gain, duration=D)
        ref_tasks.append(RefTask(make(), level, cosine(t, t0, D), gain, Q3, t))
    return c, ref_tasks


@pytest.mark.parametrize("pool", ["bottom", "spread"])
@pytest.mark.parametrize("n_tr", [1, 2, 3, 4, 5, 6])
def test_restricted_solve_count_and_sharing(n_tr, pool):
    # one coupled hierarchy (dense path): the paper's count
    t = 5.0
    c, ref_tasks = transition_stack(n_tr, POOL_BOTTOM if pool == "bottom" else POOL_SPREAD, t)
    qdot = c.step(t, Q3).ravel()
    d = c.diagnostics
    p = c.num_levels
    assert d.groups == 1
    assert d.n_transition == n_tr
    assert d.restricted_solves == 2**n_tr - 1
    assert d.solve_count == 2**n_tr  # the full solve + every strict subset (A is nonempty)
    ref, n_subsets = transition_ref(ref_tasks, 6)
    assert n_subsets == 2**n_tr
    np.testing.assert_allclose(qdot, ref, rtol=0, atol=TOL)
    # factorizations: a level is factored once per distinct subset of the transitioning
    # tasks on it and above (the prefix), never once per solve
    members_upto = np.cumsum([sum(1 for tk in ref_tasks if tk.a < 1.0 and tk.level == lv) for lv in range(1, p + 1)])
    bound = sum(2 ** int(k) for k in members_upto)
    assert d.factorizations <= bound
    if pool == "bottom":
        # levels 1-2 hold no transition: shared by all 2^n_tr solves
        assert d.factorizations < p * 2**n_tr
        assert d.factorizations <= 2 + 2 ** int(members_upto[2]) + 2**n_tr


# ---------------------------------------------------------------------------
# closed loop: Experiment-1-like run with an insertion, a removal and a swap
# ---------------------------------------------------------------------------

EXP_OBST = np.array([-2.25, 0.15])
EXP_Q0 = np.array([[-3.2, 0.4], [0.5, 2.6], [0.8, -2.4]])
T_INSERT, T_REMOVE, T_SWAP, T_END = 4.0, 5.5, 7.0, 9.0
EDIT_D = 1.0


def experiment_controller(smooth):
    shape = "cosine" if smooth else "abrupt"
    c = ts.Controller(3)
    for _ in range(3):
        c.add_level()
    c.add_task(T.Obstacle(0, EXP_OBST, 0.3, name="obs0"), 1, gain=Constant(2.0), policy="early",
               duration=0.4, shape=shape, activation_distance=0.6)
    for i in range(3):
        c.add_task(T.Circle(i, (0.0, 0.0), 1.5, name=f"circle{i}"), 2, gain=TBG(0.0, 5.0))
    # goal0 and goal1 are off the circle (they conflict with circle0 / circle1, so the
    # swap and the removal change the motion); goal2, inserted later, is on it
    c.add_task(T.Goal(0, (-0.9, 0.6), name="goal0"), 3, gain=TBG(0.0, 10.0))
    c.add_task(T.Goal(1, (1.0 * np.cos(2.0), 1.0 * np.sin(2.0)), name="goal1"), 3, gain=TBG(0.0, 10.0))
    return c


def run_experiment(dt, smooth):
    D = EDIT_D if smooth else 0.0
    shape = "cosine" if smooth else "abrupt"
    c = experiment_controller(smooth)
    q = EXP_Q0.copy()
    n = int(round(T_END / dt))
    times = dt * np.arange(n + 1)
    qdots = np.empty((n + 1, 6))
    clearance = np.empty(n + 1)
    for k, t in enumerate(times):
        if k == int(round(T_INSERT / dt)):
            c.insert(T.Goal(2, (1.5 * np.cos(-0.5), 1.5 * np.sin(-0.5)), name="goal2"), 3, t,
                     gain=TBG(0.0, 10.0), duration=D, shape=shape)
        if k == int(round(T_REMOVE / dt)):
            c.remove("circle1", t, duration=D, shape=shape)
        if k == int(round(T_SWAP / dt)):
            c.swap("circle0", "goal0", t, duration=D, shape=shape)
        qd = c.step(t, q)
        qdots[k] = qd.ravel()
        clearance[k] = np.linalg.norm(q[0] - EXP_OBST) - 0.3
        q = q + dt * qd
    return times, qdots, clearance, c


Runs = Dict[Tuple[float, bool], Tuple[np.ndarray, np.ndarray, np.ndarray, ts.Controller]]


@pytest.fixture(scope="module")
def experiment_runs() -> Runs:
    return {(dt, smooth): run_experiment(dt, smooth) for dt in (0.01, 0.005) for smooth in (True, False)}


def window_max_jump(times, qdots, lo, hi):
    jumps = np.linalg.norm(np.diff(qdots, axis=0), axis=1)
    tt = times[1:]
    m = (tt > lo) & (tt <= hi)
    return float(jumps[m].max())


@pytest.mark.parametrize("edit", ["insert", "remove", "swap", "whole run"])
def test_smooth_edits_velocity_changes_scale_with_dt(experiment_runs: Runs, edit):
    lo, hi = {"insert": (T_INSERT - 0.02, T_INSERT + EDIT_D + 0.05),
              "remove": (T_REMOVE - 0.02, T_REMOVE + EDIT_D + 0.05),
              "swap": (T_SWAP - 0.02, T_SWAP + EDIT_D + 0.05),
              "whole run": (-1.0, T_END + 1.0)}[edit]
    coarse = window_max_jump(*experiment_runs[(0.01, True)][:2], lo, hi)
    fine = window_max_jump(*experiment_runs[(0.005, True)][:2], lo, hi)
    assert fine / coarse == pytest.approx(0.5, rel=0.25), (coarse, fine)


@pytest.mark.parametrize("edit", ["insert", "remove", "swap"])
def test_abrupt_edits_jump_regardless_of_dt(experiment_runs: Runs, edit):
    te = {"insert": T_INSERT, "remove": T_REMOVE, "swap": T_SWAP}[edit]
    coarse = window_max_jump(*experiment_runs[(0.01, False)][:2], te - 0.02, te + 0.02)
    fine = window_max_jump(*experiment_runs[(0.005, False)][:2], te - 0.02, te + 0.02)
    assert coarse > 0.05
    assert fine / coarse == pytest.approx(1.0, rel=0.15), (coarse, fine)
    # and the jump is much larger than the smooth run's largest per-step change there
    smooth_fine = window_max_jump(*experiment_runs[(0.005, True)][:2], te - 0.02, te + EDIT_D + 0.05)
    assert fine > 5 * smooth_fine


def test_experiment_run_final_stack(experiment_runs):
    for smooth in (True, False):
        _, _, clearance, c = experiment_runs[(0.01, smooth)]
        assert sorted(c.task_names) == sorted(["obs0", "circle0", "circle2", "goal0", "goal1", "goal2"])
        st = {s.name: s for s in c.status()}
        assert len(c.status()) == 6  # the removed and the swapped-out entries are gone
        assert st["circle0"].level > st["goal0"].level
        assert st["obs0"].activations == 1 and st["obs0"].deactivations == 1
        assert clearance.min() >= -0.01


# ---------------------------------------------------------------------------
# TBG: prescribed time in closed loop despite an obstacle detour
# ---------------------------------------------------------------------------


def run_tbg_insertion(with_obstacle, dt=0.01, t0=1.0, tf=5.0, delta=0.01):
    c = ts.Controller(1)
    c.add_level()
    c.add_level()
    obst = np.array([0.0, 0.1])
    if with_obstacle:
        c.add_task(T.Obstacle(0, obst, 0.4, name="obs"), 1, gain=Constant(2.0), policy="early",
                   duration=0.3, activation_distance=0.9)
    q = np.array([[-2.0, 0.0]])
    rows = []
    min_clearance = np.inf
    k0 = int(round(t0 / dt))
    for k in range(int(round((tf + 0.5) / dt)) + 1):
        t = k * dt
        if k == k0:
            c.insert(T.Goal(0, (2.0, 0.3), name="goal"), 2, t,
                     gain=TBG(t0, tf, alpha0=0.0, delta=delta))
        qd = c.step(t, q)
        if k >= k0:
            rows.append((t, np.linalg.norm(qd), np.linalg.norm(c.error("goal"))))
        min_clearance = min(min_clearance, float(np.linalg.norm(q[0] - obst)) - 0.4)
        q = q + dt * qd
    return np.array(rows), c, min_clearance


@pytest.mark.parametrize("with_obstacle", [False, True])
def test_tbg_task_inserted_reaches_residual_at_tf(with_obstacle):
    t0, tf, delta = 1.0, 5.0, 0.01
    rows, c, min_clearance = run_tbg_insertion(with_obstacle, t0=t0, tf=tf, delta=delta)
    times, speed, err = rows.T
    e0 = err[0]
    # starts from (near) zero velocity: α(t0) = α0 = 0
    assert speed[0] < 1e-12
    assert speed[times <= t0 + 0.05].max() < 0.01 * e0 / (tf - t0)
    residual = e0 * delta / (1 + delta)
    e_tf = err[np.argmin(np.abs(times - tf))]
    assert residual / 2 <= e_tf <= 2 * residual, (e_tf, residual)
    # not much earlier: at the middle of the window the error is still about half
    e_mid = err[np.argmin(np.abs(times - 0.5 * (t0 + tf)))]
    assert e_mid > 0.3 * e0
    if with_obstacle:
        st = {s.name: s for s in c.status()}
        assert st["obs"].activations == 1 and st["obs"].deactivations == 1  # a real detour
        assert min_clearance >= -0.01


# ---------------------------------------------------------------------------
# obstacle encounter: early vs paper policies
# ---------------------------------------------------------------------------


def run_encounter(policy, dt=0.01, t_end=10.0, ds=0.5):
    c = ts.Controller(1)
    c.add_level()
    c.add_level()
    c.add_task(T.Obstacle(0, (0.0, 0.0), ds, name="obs"), 1, gain=Constant(2.0), policy=policy,
               duration=0.3, activation_distance=0.9)
    c.add_task(T.Goal(0, (3.0, 0.0), name="goal"), 2, gain=TBG(0.0, 8.0))
    q = np.array([[-3.0, 0.12]])
    clearance, acts = [], []
    for k in range(int(round(t_end / dt)) + 1):
        t = k * dt
        qd = c.step(t, q)
        clearance.append(np.linalg.norm(q[0]) - ds)
        st = {s.name: s for s in c.status()}["obs"]
        acts.append((st.activations, st.deactivations))
        q = q + dt * qd
    return np.array(clearance), acts, c, q


def test_early_policy_keeps_clearance_one_activation():
    clearance, acts, c, q = run_encounter("early")
    assert clearance.min() >= -0.01
    st = {s.name: s for s in c.status()}["obs"]
    assert (st.activations, st.deactivations) == (1, 1)
    # one switch on, then one switch off, in that order (no chattering in between)
    changes = [a for i, a in enumerate(acts) if i == 0 or a != acts[i - 1]]
    assert changes == [(0, 0), (1, 0), (1, 1)]
    assert np.linalg.norm(q[0] - np.array([3.0, 0.0])) < 0.1  # and it still got there


def test_paper_policy_penetrates():
    """The paper's trigger switches on only inside d_s, so the robot penetrates."""
    clearance, acts, c, _ = run_encounter("paper")
    assert clearance.min() < 0.0
    assert clearance.min() < -0.05
    st = {s.name: s for s in c.status()}["obs"]
    assert st.activations >= 1
    early, _, _, _ = run_encounter("early")
    assert early.min() > clearance.min() + 0.05


# ---------------------------------------------------------------------------
# swap
# ---------------------------------------------------------------------------


def residual(task, gain, q, t, qdot):
    J = task.jacobian(q, t)
    return float(np.linalg.norm(J @ qdot + gain.alpha(t) * task.value(q, t)))


def test_swap_moves_task_below_and_flips_residuals():
    q = np.array([[0.0, 0.0]])
    ga, gb = Constant(1.0), Constant(1.0)
    A = T.Goal(0, (1.0, 0.0), name="A")
    B = T.Goal(0, (0.0, 1.0), name="B")  # conflicts with A (both use all of robot 0)
    c = ts.Controller(1)
    c.add_level()
    c.add_level()
    c.add_task(A, 1, gain=ga)
    c.add_task(B, 2, gain=gb)
    qd_before = c.step(0.0, q).ravel()
    rA, rB = residual(A, ga, q, 0.0, qd_before), residual(B, gb, q, 0.0, qd_before)
    assert rA < 1e-12 and rB > 0.5

    c.swap("A", "B", 1.0, duration=1.0)
    assert c.task_names.count("A") == 1
    qs: Any
    qs, ts_ = [], np.arange(0.0, 2.5001, 0.01)
    for t in ts_:
        qs.append(c.step(t, q).ravel())
        names = [s.name for s in c.status()]
        assert c.task_names.count("A") == 1 and c.task_names.count("B") == 1
        if 1.0 < t < 2.0:
            assert names.count("A") == 2  # old copy leaving + new copy arriving
            assert c.diagnostics.n_transition == 2
    qs = np.array(qs)
    # continuous throughout: largest per-step change is O(dt)
    assert np.max(np.linalg.norm(np.diff(qs, axis=0), axis=1)) < 0.05
    st = c.status()
    assert [s.name for s in st].count("A") == 1
    levels = {s.name: s.level for s in st}
    assert levels["A"] > levels["B"]
    assert not any(s.leaving for s in st)
    qd_after = qs[-1]
    rA, rB = residual(A, ga, q, 2.5, qd_after), residual(B, gb, q, 2.5, qd_after)
    assert rB < 1e-12 and rA > 0.5


def test_swap_abrupt_is_immediate():
    q = np.array([[0.0, 0.0]])
    c = ts.Controller(1)
    c.add_level()
    c.add_level()
    c.add_task(T.Goal(0, (1.0, 0.0), name="A"), 1)
    c.add_task(T.Goal(0, (0.0, 1.0), name="B"), 2)
    np.testing.assert_allclose(c.step(0.0, q).ravel(), [1.0, 0.0], atol=1e-12)
    c.swap("B", "A", 0.5)  # either order names the pair
    np.testing.assert_allclose(c.step(0.5, q).ravel(), [0.0, 1.0], atol=1e-12)
    assert [s.name for s in c.status()].count("A") == 1


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


def small_controller(cap=12):
    c = ts.Controller(3, transition_cap=cap)
    c.add_level()
    c.add_level()
    for i in range(3):
        c.add_task(circle(i), 1)
    return c


def test_unknown_task_edits():
    c = small_controller()
    c.step(0.0, Q3)
    with pytest.raises(ts.UnknownTaskError, match="'nope'"):
        c.remove("nope", 0.1, duration=1.0)
    with pytest.raises(ts.UnknownTaskError, match="'ghost'"):
        c.swap("circle0", "ghost", 0.1, duration=1.0)
    with pytest.raises(ts.UnknownTaskError, match="'ghost'"):
        c.swap("ghost", "circle0", 0.1)
    with pytest.raises(ts.UnknownTaskError, match="'nope'"):
        c.error("nope")
    c.step(0.2, Q3)  # still usable


def test_negative_duration():
    c = small_controller()
    c.step(0.0, Q3)
    with pytest.raises(ts.InvalidArgumentError, match="duration"):
        c.insert(goal(0), 2, 0.1, duration=-1.0)
    with pytest.raises(ts.InvalidArgumentError, match="duration"):
        c.remove("circle0", 0.1, duration=-0.5)
    c.insert(goal(0), 2, 0.1)
    with pytest.raises(ts.InvalidArgumentError, match="duration"):
        c.swap("circle0", "goal0", 0.1, duration=-0.5)
    d = ts.Controller(1)
    d.add_level()
    with pytest.raises(ts.InvalidArgumentError, match="duration"):
        d.add_task(T.Goal(0, (0, 0)), 1, duration=-1.0)


def test_level_does_not_exist():
    c = small_controller()  # levels 1 and 2
    with pytest.raises(ts.InvalidArgumentError, match=r"level 6 does not exist .*numbered 1\.\.2"):
        c.add_task(goal(0), 6)
    for bad in (0, -1):
        with pytest.raises(ts.InvalidArgumentError, match=r"levels are numbered from 1 \(level 1 = highest"):
            c.add_task(goal(0), bad)
    with pytest.raises(ts.InvalidArgumentError, match="numbered from 1"):
        c.damping(0)
    with pytest.raises(ts.InvalidArgumentError, match="numbered from 1"):
        c.add_level(level=0)
    c.step(0.0, Q3)
    with pytest.raises(ts.InvalidArgumentError, match="level"):
        c.insert(goal(0), 3, 0.1, duration=1.0)  # levels are 1..2
    with pytest.raises(ts.InvalidArgumentError, match="numbered from 1"):
        c.insert(goal(0), 0, 0.1, duration=1.0, new_level=True)
    assert not c.has_task("goal0")


def test_levels_are_numbered_from_one():
    """add_level returns 1, 2, ...; status() reports the same numbers; a level
    inserted as number 1 pushes the others one number down."""
    c = ts.Controller(3)
    assert [c.add_level(), c.add_level(damping=0.1)] == [1, 2]
    c.add_task(circle(0), 1)
    c.add_task(goal(1), 2)
    c.step(0.0, Q3)
    assert {s.name: s.level for s in c.status()} == {"circle0": 1, "goal1": 2}
    c.insert(goal(2), 1, 0.1, new_level=True)
    assert c.num_levels == 3 and c.damping(3) == 0.1 and c.damping(1) == 0.0
    c.step(0.1, Q3)
    assert [(s.name, s.level) for s in c.status()] == [("goal2", 1), ("circle0", 2), ("goal1", 3)]
    assert c.add_level(damping=0.5, level=4) == 4 and c.damping(4) == 0.5


def test_transition_cap_with_steps_between_insertions():
    c = small_controller(cap=3)
    t = 0.0
    c.step(t, Q3)
    for i in range(3):
        c.insert(goal(i), 2, t, duration=2.0)
        t += 0.1
        c.step(t, Q3)
    assert c.diagnostics.n_transition == 3
    start = time.perf_counter()
    with pytest.raises(ts.TransitionLimitError, match="cap"):
        c.insert(T.Mean((0, 0), name="mean"), 2, t, duration=2.0)
    assert time.perf_counter() - start < 5.0
    assert not c.has_task("mean")
    c.step(t + 0.1, Q3)  # the controller keeps running with the 3 accepted transitions
    assert c.diagnostics.n_transition == 3


def test_transition_cap_raises_quickly():
    """Four insertions with a duration on a cap of 3 fail fast (no 2^n hang)."""
    c = small_controller(cap=3)
    c.step(0.0, Q3)
    start = time.perf_counter()
    with pytest.raises(ts.TransitionLimitError):
        for _i, task in enumerate([goal(0), goal(1), goal(2), T.Mean((0, 0), name="mean")]):
            c.insert(task, 2, 0.0, duration=1.0)
        c.step(0.5, Q3)
    assert time.perf_counter() - start < 5.0


def test_transition_cap_checked_at_insertion():
    """The cap is validated where the stack is edited: the 4th back-to-back insertion
    (no step in between) is rejected, and the controller keeps stepping with 3."""
    c = small_controller(cap=3)
    c.step(0.0, Q3)
    for i in range(3):
        c.insert(goal(i), 2, 0.0, duration=1.0)
    with pytest.raises(ts.TransitionLimitError):
        c.insert(T.Mean((0, 0), name="mean"), 2, 0.0, duration=1.0)
    c.step(0.5, Q3)
    assert c.diagnostics.n_transition == 3


def test_bad_positions():
    c = small_controller()
    with pytest.raises(ts.ShapeError, match="positions"):
        c.step(0.0, np.zeros((2, 2)))
    with pytest.raises(ts.ShapeError):
        c.step(0.0, np.zeros((3, 3)))
    with pytest.raises(ts.ShapeError):
        c.step(0.0, np.zeros(5))
    bad = Q3.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ts.TeamstackError):
        c.step(0.0, bad)
    bad[1, 0] = np.inf
    with pytest.raises(ts.TeamstackError):
        c.step(0.0, bad)
    np.testing.assert_array_equal(c.step(0.0, Q3).shape, (3, 2))


def test_add_task_after_running():
    c = small_controller()
    c.step(0.0, Q3)
    with pytest.raises(ts.TeamstackError, match="running"):
        c.add_task(goal(0), 2)
    c.insert(goal(0), 2, 0.1)  # the supported way
    assert c.has_task("goal0")


def _components(tasks, n_robots):
    """Connected components of robots coupled by the given tasks (written for the test)."""
    comp = list(range(n_robots))

    def root(r):
        while comp[r] != r:
            r = comp[r]
        return r

    for tk in tasks:
        rs = tk.robots if tk.robots is not None else list(range(n_robots))
        for r in rs[1:]:
            comp[root(r)] = root(rs[0])
    groups: dict[Any, list[Any]] = {}
    for tk in tasks:
        rs = tk.robots if tk.robots is not None else list(range(n_robots))
        groups.setdefault(root(rs[0]), []).append(tk)
    return list(groups.values())


@pytest.mark.parametrize("pool", ["bottom", "spread"])
@pytest.mark.parametrize("n_tr", [1, 2, 3, 4, 5, 6])
def test_split_groups_equal_dense_and_cost_per_group(n_tr, pool):
    """Independent robot groups are solved separately: the same q̇ as one dense hierarchy,
    and transitions cost 2^n_tr only within a coupled group."""
    t = 5.0
    pool_ = POOL_BOTTOM if pool == "bottom" else POOL_SPREAD
    dense, ref_tasks = transition_stack(n_tr, pool_, t, split_groups=False)
    split, _ = transition_stack(n_tr, pool_, t, split_groups=True)
    q_dense = dense.step(t, Q3).ravel()
    q_split = split.step(t, Q3).ravel()
    np.testing.assert_allclose(q_split, q_dense, rtol=0, atol=TOL)
    comps = _components(ref_tasks, 3)
    d = split.diagnostics
    assert d.groups == len(comps)
    expected = sum(2 ** sum(1 for tk in g if tk.a < 1.0) - 1 for g in comps)
    assert d.restricted_solves == expected
    assert d.n_transition == n_tr


def test_yield_to_gives_way_to_a_trigger_and_rejoins_with_a_fresh_tbg():
    """A task that gives way to a trigger ramps out while it is on and back in after; with
    rejoin_time its gain becomes a TBG starting when it comes back."""
    from teamstack.gains import TBG

    c = ts.Controller(1)
    for _ in range(3):
        c.add_level()
    c.add_task(T.Obstacle(0, (0.0, 0.0), 0.3, name="obs"), 1, gain=Constant(1.0), policy="early",
               activation_distance=1.5, duration=0.5)
    c.add_task(T.Circle(0, (-1.0, 0.5), 0.5, name="ring"), 2, gain=TBG(0.0, 1.0), duration=0.5,
               yield_to=["obs"], rejoin_time=2.0)
    c.add_task(T.Goal(0, (1.0, 0.0), name="goal"), 3, gain=Constant(1.0))
    status = lambda: {s.name: s for s in c.status()}  # noqa: E731
    approach = np.array([[-1.0, 0.0]])  # the goal drives the robot towards the obstacle
    c.step(0.0, approach)
    assert status()["obs"].activations == 1  # switched on at t = 0
    c.step(0.1, approach)
    c.step(0.35, approach)
    st = status()
    assert 0.0 < st["ring"].activation < 1.0 and st["ring"].deactivations == 1
    c.step(0.7, approach)
    assert status()["ring"].activation == 0.0
    away = np.array([[0.5, 0.0]])  # the goal now drives it away: the trigger switches off
    c.step(2.0, away)
    assert status()["obs"].deactivations == 1
    c.step(2.1, away)  # the ring comes back from here, with TBG(2.1, 4.1)
    c.step(3.1, away)
    st = status()
    assert st["ring"].activation == 1.0 and st["ring"].activations == 2
    assert st["ring"].alpha == pytest.approx(TBG(2.1, 4.1).alpha(3.1), rel=1e-12)


def test_yield_to_must_name_a_trigger_in_the_stack():
    c = ts.Controller(1)
    c.add_level()
    c.add_task(T.Goal(0, (1.0, 0.0), name="goal"), 1)
    with pytest.raises(ts.UnknownTaskError, match="nope"):
        c.add_task(T.Circle(0, (0, 0), 1.0, name="ring"), 1, yield_to=["nope"])
    with pytest.raises(ts.InvalidArgumentError, match="state-triggered"):
        c.add_task(T.Circle(0, (0, 0), 1.0, name="ring"), 1, yield_to=["goal"])
    with pytest.raises(ts.InvalidArgumentError, match="rejoin_time"):
        c.add_task(T.Obstacle(0, (0, 0), 0.2, name="obs"), 1, policy="early")
        c.add_task(T.Circle(0, (0, 0), 1.0, name="ring"), 1, yield_to=["obs"], rejoin_time=-1.0)


def test_no_leaked_objects_at_exit_with_python_tasks_in_a_controller():
    """A controller holding a task defined in Python, both module globals whose callables
    refer to the module: the collector must see the controller's references to its tasks,
    or the objects leak at interpreter exit (nanobind reports them)."""
    import subprocess
    import sys

    script = (
        "import numpy as np, teamstack as ts\n"
        "c = ts.Controller(2); c.add_level(); c.add_level()\n"
        "x = ts.tasks.Custom(1, lambda q, t: [q[0, 0] - q[1, 0]], lambda q, t: np.array([[1., 0, -1, 0]]),"
        " robots=[0, 1], name='dx')\n"
        "c.add_task(x, 1)\n"
        "c.add_task(ts.tasks.Mean((0, 0), name='m'), 2)\n"
        "c.step(0.0, np.array([[0., 0], [1, 1]]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr, proc.stderr


def test_removing_a_task_already_in_transition_does_not_count_twice():
    """Reversing an insertion (remove while it ramps in) keeps one task in transition."""
    c = ts.Controller(1, transition_cap=1)
    c.add_level()
    c.add_task(T.Circle(0, (0.0, 0.0), 1.0, name="ring"), 1)
    c.insert(T.Goal(0, (1.0, 0.0), name="goal"), 1, 0.0, duration=1.0)
    c.remove("goal", 0.5, duration=1.0)  # no step in between: the ramp is reversed
    c.step(0.6, np.array([[0.5, 0.5]]))
    assert c.diagnostics.n_transition == 1
    with pytest.raises(ts.TransitionLimitError):
        c.remove("ring", 0.6, duration=1.0)  # a second task in transition exceeds the cap
