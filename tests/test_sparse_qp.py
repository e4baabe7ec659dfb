"""The fast path of the inequality solve (docs/design.md#inequalities): `teamstack.SparseQP`
and its use by `solve_hierarchy` / `HierarchySolver`.

* SparseQP against Clarabel (an interior-point QP solver) on random feasible problems with
  sparse rows, identity, block-diagonal and dense objectives; KKT conditions from the
  kernel's own working set and multipliers; infeasible bounds detected (Clarabel agrees
  that there is no common point); degenerate rows; warm starts across shape changes.
* solve_hierarchy with the fast path against the general lexicographic path forced
  (fast_path=False) on hundreds of random hierarchies: q̇ and every level's slack norm,
  residual, rank and active rows.
* Prepared levels (HierarchySolver.prepare / set_bounds / set_rate): the same answers as
  solving fresh levels, and bad input refused.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import teamstack as ts
from teamstack.errors import TeamstackError

clarabel = pytest.importorskip("clarabel")

INF = np.inf


def clarabel_solve(J, t, A, lo, hi):
    """min ½‖Jx − t‖² s.t. lo <= A x <= hi by Clarabel; None when it reports infeasibility."""
    rows, b = [], []
    for i in range(A.shape[0]):
        if np.isfinite(hi[i]):
            rows.append(A[i])
            b.append(hi[i])
        if np.isfinite(lo[i]):
            rows.append(-A[i])
            b.append(-lo[i])
    n = J.shape[1]
    G = np.array(rows).reshape(-1, n)
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-12
    s.max_iter = 400
    P = sp.csc_matrix(np.triu(J.T @ J))
    cones = [clarabel.NonnegativeConeT(G.shape[0])] if G.shape[0] else []
    sol = clarabel.DefaultSolver(P, -J.T @ t, sp.csc_matrix(G), np.array(b, dtype=float), cones, s).solve()
    status = str(sol.status)
    if "Infeasible" in status:
        return None
    assert status == "Solved", status
    return np.array(sol.x)


def random_qp(rng, kind):
    n = int(rng.integers(2, 9))
    m = int(rng.integers(1, 3 * n))
    if kind == "identity":
        J = np.eye(n)
    elif kind == "blocks":
        J = np.zeros((n, n))
        for c in range(0, n, 2):
            s = slice(c, min(c + 2, n))
            J[s, s] = rng.normal(size=J[s, s].shape) + 2 * np.eye(J[s, s].shape[0])
    else:
        J = rng.normal(size=(n + 2, n))
    A = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.4)
    x0 = rng.normal(size=n)  # a point inside the bounds: feasible by construction
    v = A @ x0
    lo = v - rng.random(m) * 0.5
    hi = v + rng.random(m) * 0.5
    lo[rng.random(m) < 0.3] = -INF
    hi[rng.random(m) < 0.3] = INF
    if m >= 2 and rng.random() < 0.3:  # degenerate: a row repeated with the same bounds
        A[1], lo[1], hi[1] = A[0], lo[0], hi[0]
    t = 3 * rng.normal(size=J.shape[0])
    return J, t, A, lo, hi


@pytest.mark.parametrize("kind", ["identity", "blocks", "dense"])
def test_kernel_against_clarabel_and_kkt(kind):
    rng = np.random.default_rng({"identity": 1, "blocks": 2, "dense": 3}[kind])
    qp = ts.SparseQP()
    for _ in range(80):
        J, t, A, lo, hi = random_qp(rng, kind)
        if kind == "identity":
            qp.set_identity_objective(J.shape[1])
        else:
            qp.set_objective(J)
        x, rep = qp.solve(A, lo, hi, t)
        assert not rep.infeasible and not rep.hit_cap
        ref = clarabel_solve(J, t, A, lo, hi)
        assert ref is not None
        assert np.allclose(x, ref, atol=1e-6 * (1 + np.abs(ref).max())), (x, ref)
        # feasibility and KKT from the working set: Jᵀ(Jx − t) + Σ λ side a = 0, λ >= 0
        v = A @ x
        assert np.all(v <= hi + 1e-9) and np.all(v >= lo - 1e-9)
        g = J.T @ (J @ x - t)
        for r, side, lam in zip(rep.rows, rep.sides, rep.multipliers):
            assert lam >= -1e-9
            assert abs(v[r] - (hi[r] if side > 0 else lo[r])) < 1e-9
            g += lam * side * A[r]
        assert np.linalg.norm(g) < 1e-8 * (1 + np.linalg.norm(J.T @ t))


def test_kernel_infeasible_and_never_nan():
    rng = np.random.default_rng(7)
    qp = ts.SparseQP()
    found = 0
    for _ in range(60):
        n = int(rng.integers(2, 6))
        m = int(rng.integers(2, 10))
        A = rng.normal(size=(m, n))
        lo = rng.normal(size=m)
        hi = lo + rng.random(m)
        qp.set_identity_objective(n)
        x, rep = qp.solve(A, lo, hi, rng.normal(size=n))
        assert np.all(np.isfinite(x))
        ref = clarabel_solve(np.eye(n), np.zeros(n), A, lo, hi)
        assert rep.infeasible == (ref is None)
        found += rep.infeasible
    assert found > 10
    # x >= 1 and x <= 0 hidden among other rows
    qp.set_identity_objective(2)
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    x, rep = qp.solve(A, [1.0, -5.0, -INF], [INF, 5.0, 0.0], [0.0, 0.0])
    assert rep.infeasible and np.all(np.isfinite(x))


def test_kernel_rows_meeting_on_a_face():
    """Rows held on a face: combinations of r < n base rows with lower bounds at their values
    at a point x*, and minus their sum bounded the same way, so every row is tight on the
    face B x = B x* and the bounds agree only to round-off. Feasible (never reported
    infeasible); the answer is the projection of t onto the face (closed form)."""
    rng = np.random.default_rng(5)
    qp = ts.SparseQP()
    for _ in range(200):
        n = int(rng.integers(3, 9))
        r = int(rng.integers(1, n))
        B = rng.normal(size=(r, n))
        xs = 3 * rng.normal(size=n)
        C = rng.normal(size=(int(rng.integers(r + 1, 3 * n)), r))
        A = np.vstack([C @ B, -(C.sum(0) @ B)[None, :]])
        t = 3 * rng.normal(size=n)
        qp.set_identity_objective(n)
        x, rep = qp.solve(A, A @ xs, np.full(A.shape[0], INF), t)
        assert not rep.infeasible and not rep.hit_cap
        xe = t - np.linalg.pinv(B) @ (B @ t - B @ xs)
        assert np.linalg.norm(x - xe) <= 1e-10 * (1 + np.linalg.norm(xe))


def test_kernel_warm_start_across_shapes():
    rng = np.random.default_rng(5)
    warm = ts.SparseQP()
    for _ in range(60):
        J, t, A, lo, hi = random_qp(rng, "dense")  # a new shape every time
        warm.set_objective(J)
        cold = ts.SparseQP()
        cold.set_objective(J)
        xw, _ = warm.solve(A, lo, hi, t)
        xc, _ = cold.solve(A, lo, hi, t)
        assert np.allclose(xw, xc, atol=1e-9 * (1 + np.abs(xc).max()))
    # the same problem again, warm: one iteration
    x1, r1 = warm.solve(A, lo, hi, t)
    x2, r2 = warm.solve(A, lo, hi, t)
    assert r2.iterations == 1 and np.allclose(x1, x2, atol=1e-14)


def test_kernel_bad_input():
    qp = ts.SparseQP()
    with pytest.raises(TeamstackError):
        qp.solve(np.eye(2), [0, 0], [1, 1], [0, 0])  # no objective yet
    with pytest.raises(TeamstackError):
        qp.set_objective(np.array([[1.0, 2.0], [2.0, 4.0]]))  # rank deficient
    qp.set_identity_objective(2)
    with pytest.raises(TeamstackError):
        qp.solve(np.eye(3), [0, 0, 0], [1, 1, 1], [0, 0])  # columns
    with pytest.raises(TeamstackError):
        qp.solve(np.eye(2), [0, 2], [1, 1], [0, 0])  # lower > upper
    with pytest.raises(TeamstackError):
        qp.solve(np.eye(2), [0, 0], [1, 1], [0, np.nan])


def random_hierarchy(rng):
    n = int(rng.integers(2, 8))
    levels = []
    for _ in range(int(rng.integers(1, 3))):
        m = int(rng.integers(1, 8))
        J = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.6)
        lo = rng.normal(size=m) - 1.5 * rng.random()
        hi = lo + 3 * rng.random(m) + 1e-3
        lo[rng.random(m) < 0.3] = -INF
        hi[rng.random(m) < 0.2] = INF
        if m >= 2 and rng.random() < 0.2:
            J[1], lo[1], hi[1] = J[0], lo[0], hi[0]
        levels.append(ts.Level(J, lower=lo, upper=hi))
    Je = np.eye(n) if rng.random() < 0.5 else rng.normal(size=(n + int(rng.integers(0, 3)), n))
    if rng.random() < 0.3:  # the same equality level given by bounds lower = upper
        r = rng.normal(size=Je.shape[0])
        levels.append(ts.Level(Je, lower=r, upper=r))
    else:
        levels.append(ts.Level(Je, 2 * rng.normal(size=Je.shape[0])))
    levels.append(ts.Level(rng.normal(size=(2, n)), lower=[-1, -INF], upper=[1, 0.5]))
    levels.append(ts.Level(rng.normal(size=(1, n)), [1.0]))
    return levels


def same_reports(a, b):
    assert np.allclose(a.qdot, b.qdot, atol=1e-8 * (1 + np.abs(b.qdot).max()))
    for x, y in zip(a.levels, b.levels):
        tol = 1e-8 * (1 + y.residual)
        assert abs(x.slack_norm - y.slack_norm) < tol and abs(x.residual - y.residual) < tol
        assert x.rank == y.rank and x.rows == y.rows
        assert list(x.active) == list(y.active)


def test_fast_path_matches_general_path():
    rng = np.random.default_rng(11)
    fast, general = ts.HierarchySolver(), ts.HierarchySolver(fast_path=False)
    used = fell_back = capped = least = 0
    for _ in range(400):
        levels = random_hierarchy(rng)
        a, b = fast.solve(levels), general.solve(levels)
        assert not b.fast_path
        assert a.fast_path or not a.least_violation
        used += a.fast_path
        fell_back += a.fast_path_fallback
        least += a.least_violation
        if any(r.hit_cap for r in b.levels):
            # the general path stopped at its cap (degenerate rows): the fast path does no worse
            capped += 1
            if not a.fast_path:
                continue
            for x, y in zip(a.levels, b.levels):
                if abs(x.slack_norm - y.slack_norm) > 1e-8 * (1 + y.slack_norm):
                    assert x.slack_norm < y.slack_norm
                    break
            continue
        same_reports(a, b)
        c = ts.solve_hierarchy(levels)
        assert c.fast_path == a.fast_path
        same_reports(c, b)
    # infeasible prefixes: the least-violation step answers; the general path only for the few
    # whose level optimum it does not certify (ill-conditioned rows)
    assert used > 100 and least > 30 and 5 * fell_back < least and capped < 10


def test_fast_path_conditions():
    n = 3
    speed = ts.Level(np.eye(n), lower=-np.ones(n), upper=np.ones(n))
    goal = ts.Level(np.eye(n), 2 * np.ones(n))
    r = ts.solve_hierarchy([speed, goal])
    assert r.fast_path and np.allclose(r.qdot, 1.0)
    assert r.levels[0].rank == 0 and r.levels[1].rank == n and list(r.levels[0].active) == [0, 1, 2]
    assert abs(r.levels[1].slack_norm - np.sqrt(3)) < 1e-14
    # damped, rank-deficient or mixed first equality level, damped prefix: general path
    for levels in ([speed, ts.Level(np.eye(n), 2 * np.ones(n), 0.1)],
                   [speed, ts.Level(np.eye(n)[:2], [2.0, 2.0])],
                   [ts.Level(np.eye(n), lower=-np.ones(n), upper=np.ones(n), damping=0.1), goal],
                   [speed, ts.Level(np.eye(n), lower=[2, 2, 0], upper=[2, 2, 1])]):
        r = ts.solve_hierarchy(levels)
        assert not r.fast_path and not r.fast_path_fallback
        same_reports(r, ts.solve_hierarchy(levels, fast_path=False))
    # infeasible prefix: the fast path's least-violation step, least violation on level 1
    bad = ts.Level(np.array([[1.0, 0, 0], [1.0, 0, 0]]), lower=[1.0, -INF], upper=[INF, 0.0])
    r = ts.solve_hierarchy([bad, goal])
    assert r.fast_path and r.least_violation and not r.fast_path_fallback
    assert r.levels[0].rank == 1 and r.levels[1].rank == n - 1
    assert np.allclose(r.qdot, [0.5, 2, 2]) and abs(r.levels[0].slack_norm - np.sqrt(0.5)) < 1e-12


def test_prepared_levels():
    rng = np.random.default_rng(13)
    N = 4
    n = 2 * N
    th = 2 * np.pi * np.arange(8) / 8
    Js = np.kron(np.eye(N), np.c_[np.cos(th), np.sin(th)])
    Jb = rng.normal(size=(5, n))
    levels = [ts.Level(Js, upper=np.full(8 * N, 0.5)), ts.Level(Jb, lower=np.full(5, -0.3), upper=np.full(5, INF)),
              ts.Level(np.eye(n), np.zeros(n))]
    s = ts.HierarchySolver()
    s.prepare(levels)
    fresh = ts.HierarchySolver(fast_path=False)
    for k in range(30):
        lb = -0.3 + 0.1 * rng.normal(size=5) + (1.0 if k == 20 else 0.0)  # k = 20: infeasible
        g = rng.normal(size=n)
        s.set_bounds(2, lower=lb)
        s.set_rate(3, g)
        a = s.solve()
        b = fresh.solve([levels[0], ts.Level(Jb, lower=lb, upper=np.full(5, INF)), ts.Level(np.eye(n), g)])
        same_reports(a, b)
        if k == 20:  # infeasible: the least-violation step answers
            assert a.fast_path and a.least_violation
    assert len(s.prepared) == 3 and np.allclose(s.prepared[1].lower, lb)
    with pytest.raises(TeamstackError, match="numbered from 1"):
        s.set_bounds(0, lower=np.zeros(8 * N))
    with pytest.raises(TeamstackError):
        s.set_bounds(4, lower=np.zeros(5))
    with pytest.raises(TeamstackError):
        s.set_bounds(2, lower=np.zeros(4))  # size
    with pytest.raises(TeamstackError):
        s.set_bounds(1, lower=np.zeros(8 * N))  # level 1 was prepared without a lower side
    with pytest.raises(TeamstackError):
        s.set_bounds(2, lower=np.full(5, np.nan))
    with pytest.raises(TeamstackError):
        s.set_rate(2, np.zeros(5))  # a bounded level
    with pytest.raises(TeamstackError):
        ts.HierarchySolver().solve()  # nothing prepared
    assert np.allclose(s.prepared[1].lower, lb)  # the refused updates changed nothing
