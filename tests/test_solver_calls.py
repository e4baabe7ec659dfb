"""How data reaches the hierarchy solver from Python, and that every way gives the right answer.

* `HierarchySolver.set_bounds` / `set_rate` read float64 numpy arrays (and other float64
  buffers) in place and convert anything else (lists, float32, strided or byte-swapped
  arrays): each form gives the answer of the closed form for the values it holds; more than
  one dimension, NaN, wrong sizes and non-numbers are refused, and a refused call changes
  nothing.
* `solve_hierarchy(levels)` / `HierarchySolver.solve(levels)` take any sequence of Levels;
  the levels are copied into storage reused from call to call, so a run of problems of
  changing shapes and kinds (equality-only, bounded, small, larger than what is kept
  between calls) must give each problem its own closed-form answer; anything but Levels is
  refused with a TypeError naming the index.

Closed forms: Level(I, lower=lo, upper=hi) over Level(I, g) gives clip(g, lo, hi) (the
first level has zero slack, the second then minimizes ‖q̇ − g‖ over the box, separable);
one equality level with an invertible J gives J⁻¹ rate.
"""

from __future__ import annotations

import array

import numpy as np
import pytest

import teamstack as ts
from teamstack.errors import ShapeError, TeamstackError

INF = np.inf


def box_problem(lo, hi, g):
    n = len(g)
    return [ts.Level(np.eye(n), lower=lo, upper=hi), ts.Level(np.eye(n), g)]


def test_setter_forms_give_the_closed_form():
    rng = np.random.default_rng(3)
    n = 6
    lo0, hi0, g0 = -np.ones(n), np.ones(n), np.zeros(n)
    s = ts.HierarchySolver()
    s.prepare(box_problem(lo0, hi0, g0))
    for _ in range(20):
        lo = -rng.uniform(0.1, 1.0, n)
        hi = rng.uniform(0.1, 1.0, n)
        g = rng.normal(scale=1.5, size=n)
        wide = np.repeat(hi, 2)  # hi as a strided view: wide[::2]
        swapped = g.astype(">f8")  # byte-swapped
        forms = [
            (lo, hi, g),  # float64 numpy: read in place
            (list(lo), tuple(hi), list(g)),  # converted
            (array.array("d", lo), wide[::2], swapped),  # a float64 buffer; strided; byte-swapped
        ]
        for flo, fhi, fg in forms:
            s.set_bounds(1, lower=flo, upper=fhi)
            s.set_rate(2, fg)
            r = s.solve()
            assert np.allclose(r.qdot, np.clip(g, lo, hi), rtol=0, atol=1e-12)
        # float32 values: the answer for the values as float32 holds them
        s.set_bounds(1, lower=lo.astype(np.float32), upper=hi.astype(np.float32))
        s.set_rate(2, g.astype(np.float32))
        r = s.solve()
        want = np.clip(g.astype(np.float32).astype(float), lo.astype(np.float32), hi.astype(np.float32))
        assert np.allclose(r.qdot, want, rtol=0, atol=1e-12)
    # one side only: None keeps the other
    s.set_bounds(1, lower=np.full(n, -0.5), upper=np.full(n, 0.5))
    s.set_bounds(1, upper=np.full(n, 0.25))
    s.set_rate(2, np.linspace(-1, 1, n))
    assert np.allclose(s.solve().qdot, np.clip(np.linspace(-1, 1, n), -0.5, 0.25), rtol=0, atol=1e-12)
    # a read-only array is read as well
    ro = np.linspace(-2, 2, n)
    ro.flags.writeable = False
    s.set_rate(2, ro)
    assert np.allclose(s.solve().qdot, np.clip(ro, -0.5, 0.25), rtol=0, atol=1e-12)


def test_setters_refuse_bad_input_and_change_nothing():
    n = 4
    s = ts.HierarchySolver()
    s.prepare(box_problem(-np.ones(n), np.ones(n), np.zeros(n)))
    s.set_rate(2, np.full(n, 0.5))
    before = s.solve().qdot.copy()
    with pytest.raises(ShapeError, match="1-D"):
        s.set_bounds(1, lower=-np.ones((2, 2)))  # the right count, two dimensions
    with pytest.raises(ShapeError, match="1-D"):
        s.set_rate(2, np.zeros((n, 1)))
    with pytest.raises(ShapeError, match="expected 4 values"):
        s.set_rate(2, np.zeros(n + 1))
    with pytest.raises(ShapeError):
        s.set_bounds(1, upper=np.ones(n - 1))
    with pytest.raises(TeamstackError, match="finite"):
        s.set_rate(2, [0.0, np.nan, 0.0, 0.0])
    with pytest.raises(TeamstackError, match="nan"):
        s.set_bounds(1, lower=np.array([np.nan, 0, 0, 0]))
    with pytest.raises(TeamstackError, match="lower <= upper"):
        s.set_bounds(1, lower=np.full(n, 2.0))  # above the upper bounds
    with pytest.raises(TeamstackError, match="expected an array of numbers"):
        s.set_rate(2, "abcd")
    with pytest.raises(TeamstackError, match="got None"):
        s.set_rate(2, None)
    with pytest.raises(TeamstackError, match="numbered from 1"):
        s.set_rate(0, np.zeros(n))
    assert np.array_equal(s.solve().qdot, before)
    assert np.array_equal(s.prepared[0].lower, -np.ones(n)) and np.array_equal(s.prepared[1].rate, np.full(n, 0.5))


def test_level_sequences_of_changing_shapes():
    rng = np.random.default_rng(5)
    solver = ts.HierarchySolver()
    # n = 300: 2 x 300² Jacobian values, more than the binding keeps between calls
    sizes = [2, 3, 7, 300, 4, 300, 2]
    for trial in range(40):
        n = sizes[trial % len(sizes)]
        if trial % 3 == 2:  # one equality level
            J = rng.normal(size=(n, n)) + 3 * np.eye(n)
            rate = rng.normal(size=n)
            levels = [ts.Level(J, rate)]
            want = np.linalg.solve(J, rate)
        else:
            lo, hi = -rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n)
            g = rng.normal(size=n)
            levels = box_problem(lo, hi, g)
            want = np.clip(g, lo, hi)
        for got in (ts.solve_hierarchy(levels), ts.solve_hierarchy(tuple(levels)), solver.solve(levels),
                    solver.solve(tuple(levels))):
            assert got.qdot.shape == (n,) and len(got.levels) == len(levels)
            assert np.allclose(got.qdot, want, rtol=0, atol=1e-9 * max(1.0, np.abs(want).max()))
    lv = box_problem(-np.ones(2), np.ones(2), np.zeros(2))
    with pytest.raises(TypeError, match=r"levels\[1\]: expected a teamstack.Level, got ndarray"):
        ts.solve_hierarchy([lv[0], np.eye(2)])  # type: ignore[list-item]
    with pytest.raises(TypeError, match="sequence of teamstack.Level"):
        solver.solve(3)  # type: ignore[arg-type]
    with pytest.raises(TeamstackError, match="at least one level"):
        ts.solve_hierarchy([])
    with pytest.raises(ShapeError, match="columns"):
        solver.solve([lv[0], ts.Level(np.eye(3), np.zeros(3))])
    # after the refusals the stored levels are those of the next call
    assert np.allclose(solver.solve(lv).qdot, 0.0, atol=1e-15)


def crowd_stack(rng, N, Jb, lb, g):
    th = 2 * np.pi * np.arange(8) / 8
    Js = np.kron(np.eye(N), np.c_[np.cos(th), np.sin(th)])
    return [ts.Level(Js, upper=np.full(8 * N, 0.5)), ts.Level(Jb, lower=lb, upper=np.full(len(lb), INF)),
            ts.Level(np.eye(2 * N), g)]


def test_repeated_jacobians_reuse_rows_and_stay_right():
    """solve(levels) with the Jacobians of the last call reuses the fast path's rows: stacks A
    and B of the same shapes but other Jacobians, interleaved with prepared solves of a third,
    with bounds moving and some steps infeasible (least violation), must each give the answer
    of the general lexicographic path on a fresh solver."""
    rng = np.random.default_rng(21)
    N = 4
    n = 2 * N
    JA, JB, JP = (rng.normal(size=(5, n)) for _ in range(3))
    s = ts.HierarchySolver()
    s.prepare(crowd_stack(rng, N, JP, np.full(5, -0.3), np.zeros(n)))
    schedule = ["A", "A", "A", "B", "A", "P", "A", "A", "B", "B", "P", "P", "A"] * 3
    for step, who in enumerate(schedule):
        lb = -0.3 + 0.1 * rng.normal(size=5) + (1.0 if step % 7 == 3 else 0.0)  # some steps infeasible
        g = rng.normal(size=n)
        J = {"A": JA, "B": JB, "P": JP}[who]
        levels = crowd_stack(rng, N, J, lb, g)
        if who == "P":
            s.set_bounds(2, lower=lb)
            s.set_rate(3, g)
            got = s.solve()
        else:
            got = s.solve(levels) if step % 2 else ts.solve_hierarchy(levels)
        ref = ts.HierarchySolver(fast_path=False).solve(levels)
        assert np.allclose(got.qdot, ref.qdot, rtol=0, atol=1e-9), (step, who)
        for a, b in zip(got.levels, ref.levels):
            assert abs(a.slack_norm - b.slack_norm) <= 1e-9 * max(1.0, b.slack_norm), (step, who)


def test_levels_changing_one_at_a_time_stay_right():
    """solve(levels) carries over the fast path's rows of every level whose Jacobian equals the
    last call's and gathers the others (the objective's factor is kept while level k*'s
    Jacobian is unchanged): a sequence where, step by step, the speed level, the barrier level,
    the objective (a full-rank non-identity Jacobian) or nothing changes — including a change
    of only the sign of zeros — must give each problem the Clarabel lexicographic reference's
    answer, the general path's, and its KKT conditions."""
    from test_inequality import ReferenceFailed, kkt_residuals, reference

    rng = np.random.default_rng(8)
    N = 3
    n = 2 * N
    th = 2 * np.pi * np.arange(8) / 8
    speeds = [np.kron(np.eye(N), np.c_[np.cos(th + a), np.sin(th + a)]) for a in (0.0, 0.2)]
    barriers = [rng.normal(size=(4, n)) for _ in range(2)]
    objectives = [np.eye(n) + 0.3 * rng.normal(size=(n, n)) for _ in range(2)]
    s = ts.HierarchySolver()
    pick = [0, 0, 0]
    compared = least = 0
    for step in range(40):
        what = step % 5  # 0: speed, 1: barrier, 2: objective, 3: nothing, 4: zeros' signs
        if what < 3:
            pick[what] = 1 - pick[what]
        Js, Jb, Je = speeds[pick[0]].copy(), barriers[pick[1]].copy(), objectives[pick[2]].copy()
        if what == 4:
            Js[Js == 0.0] = -0.0
        lb = -0.3 + 0.1 * rng.normal(size=4) + (1.5 if step % 6 == 2 else 0.0)  # some steps infeasible
        g = rng.normal(size=n)
        levels = [(Js, np.full(8 * N, -INF), np.full(8 * N, 0.5), 0.0), (Jb, lb, np.full(4, INF), 0.0),
                  (Je, g, g.copy(), 0.0)]
        L = [ts.Level(J, lower=lo, upper=hi) if k < 2 else ts.Level(J, lo) for k, (J, lo, hi, _) in enumerate(levels)]
        got = s.solve(L) if step % 2 else ts.solve_hierarchy(L)
        assert got.fast_path and not got.fast_path_fallback and got.fallback_reason is None, step
        least += got.least_violation
        general = ts.HierarchySolver(fast_path=False).solve(L)
        assert np.allclose(got.qdot, general.qdot, rtol=0, atol=1e-9), step
        kkt, feas = kkt_residuals(levels, got.qdot)
        assert max(kkt) <= 1e-8 and feas <= 1e-9, (step, kkt, feas)
        try:
            ref_x, ref_w = reference(levels)
        except ReferenceFailed:
            continue
        compared += 1
        assert np.linalg.norm(got.qdot - ref_x) <= 1e-6 * (1 + np.linalg.norm(ref_x)), step
        for a, w in zip(got.levels, ref_w):
            assert abs(a.slack_norm - np.linalg.norm(w)) <= 1e-6 * (1 + np.linalg.norm(w)), step
    assert compared >= 30 and least >= 5, (compared, least)


def test_level_arrays_are_read_only_views_of_the_checked_values():
    """A Level's values are validated when it is made (the solves then check only the column
    counts), so its jacobian and rate are read-only: writing NaN into them is refused."""
    J = np.array([[1.0, 2.0], [0.0, 1.0]])
    L = ts.Level(J, [1.0, 2.0])
    assert np.array_equal(L.jacobian, J) and np.array_equal(L.rate, [1.0, 2.0])
    for arr in (L.jacobian, L.rate):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = np.nan
    B = ts.Level(J, lower=[-1.0, -INF], upper=[1.0, 2.0])
    with pytest.raises(ValueError):
        B.jacobian[1, 1] = np.inf
    np.testing.assert_allclose(ts.solve_hierarchy([L]).qdot, np.linalg.solve(J, [1.0, 2.0]), atol=1e-12)


def test_fallback_reason_names_why_the_fast_path_gave_way():
    """A solver whose iteration cap is one iteration cannot finish the least-violation step of
    an overlapping crowd: the general path answers and the result says why; answered by the
    fast path, the reason is None."""
    from test_inequality import crowd_levels

    levels = crowd_levels(10)
    L = [ts.Level(J, lower=lo, upper=hi) for J, lo, hi, _ in levels]
    ok = ts.HierarchySolver().solve(L)
    assert ok.fast_path and ok.least_violation and ok.fallback_reason is None
    capped = ts.HierarchySolver(max_iterations=1).solve(L)
    assert capped.fast_path_fallback and not capped.fast_path
    assert isinstance(capped.fallback_reason, str) and "cap" in capped.fallback_reason, capped.fallback_reason


def test_level_refuses_a_nonfinite_jacobian_entry_anywhere():
    """The Jacobian's finiteness is checked while it is copied (two rows at a time, then an
    odd last row): a NaN or ±inf at any position of a float64 C-contiguous array, of an even
    or odd row count, is refused and named; so it is for a Fortran-ordered copy (the
    converting path)."""
    for m, n in [(1, 3), (2, 3), (5, 4), (6, 1)]:
        for bad in (np.nan, np.inf, -np.inf):
            for i in range(m):
                for j in range(n):
                    J = np.ones((m, n))
                    J[i, j] = bad
                    for arr in (J, np.asfortranarray(J)):
                        with pytest.raises(TeamstackError, match=r"jacobian: expected finite values"):
                            ts.Level(arr, np.zeros(m))
                        with pytest.raises(TeamstackError, match=r"jacobian: expected finite values"):
                            ts.Level(arr, upper=np.ones(m))
        J = np.arange(1.0, m * n + 1).reshape(m, n)
        assert np.array_equal(ts.Level(J, np.zeros(m)).jacobian, J)
        assert np.array_equal(ts.Level(J, lower=-np.ones(m)).jacobian, J)


def test_levels_lent_to_a_solve_come_back_intact():
    """solve(levels) borrows each Level's arrays for the call instead of copying them: after a
    solve, after one refused for a non-Level entry, and with one Level listed twice, every
    Level (and a view of its Jacobian taken before) still holds its values, and the answers
    are the closed forms (a box over a goal: clip)."""
    rng = np.random.default_rng(5)
    n = 4
    lo, hi, g = -np.ones(n), np.ones(n), 3 * rng.normal(size=n)
    J = np.eye(n)
    box, goal = ts.Level(J, lower=lo, upper=hi), ts.Level(J, g)
    view = box.jacobian
    for _ in range(3):
        np.testing.assert_allclose(ts.solve_hierarchy([box, goal]).qdot, np.clip(g, lo, hi), atol=1e-12)
        with pytest.raises(TypeError, match=r"levels\[2\]"):
            ts.solve_hierarchy([box, goal, "not a level"])  # type: ignore[list-item]
        with pytest.raises(ShapeError, match=r"levels\[1\].jacobian: expected 4 columns"):
            ts.HierarchySolver().solve([box, ts.Level(np.ones((1, 3)), upper=[1.0]), goal])
        # the box twice (the second one is a copy of the lent arrays), then the goal twice
        np.testing.assert_allclose(ts.HierarchySolver().solve([box, box, goal, goal]).qdot, np.clip(g, lo, hi),
                                   atol=1e-12)
        for L, want in ((box, J), (goal, J)):
            assert np.array_equal(L.jacobian, want)
        assert np.array_equal(view, J) and np.array_equal(goal.rate, g)
        assert np.array_equal(box.lower, lo) and np.array_equal(box.upper, hi)
