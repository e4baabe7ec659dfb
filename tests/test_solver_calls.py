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
