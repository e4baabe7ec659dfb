"""Inequality levels of `solve_hierarchy` (docs/design.md#inequalities) against independent references.

Three independent checks, on a few hundred random problems (feasible, infeasible,
degenerate, rank-deficient, mixed equality/inequality, damped):

* a lexicographic reference written as a sequence of convex QPs in (q̇, w) solved by
  Clarabel's interior-point method (tight tolerances): level k minimizes ½‖w_k‖² (+ ½λ²‖q̇ −
  q̇_{k−1}‖²) subject to the rows of the levels above fixed at their optimal values (rows
  with nonzero slack, equality rows) or kept on their bounds (rows at zero slack), then a
  last QP takes the smallest norm. Agreement of slacks and q̇ to the reference's accuracy.
* KKT conditions per level at the returned q̇ (undamped problems): the gradient of each
  level's violation is a combination of the rows above that bind, with multipliers of the
  right signs (found by bounded least squares, scipy.optimize.lsq_linear); feasibility of
  every level's zero-slack rows; strict priority: each level's slack is unchanged by the
  levels below (slack_norm == residual to round-off).
* DAQP's hierarchical mode (soft priorities, ~1e-6) on problems with unit-norm rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import teamstack as ts
from conftest import crowd_rows  # the shared crowd rows (speed polygons, pair barriers)

clarabel = pytest.importorskip("clarabel")
import scipy.sparse as sp  # noqa: E402


class ReferenceFailed(Exception):
    pass


def clarabel_qp(P, q, Aeq, beq, G, h):
    """min ½ zᵀ P z + qᵀ z subject to Aeq z = beq, G z <= h (Clarabel, interior point)."""
    A = sp.csc_matrix(np.vstack([Aeq, G]))
    b = np.concatenate([beq, h])
    cones = []
    if Aeq.shape[0]:
        cones.append(clarabel.ZeroConeT(Aeq.shape[0]))
    if G.shape[0]:
        cones.append(clarabel.NonnegativeConeT(G.shape[0]))
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-12
    s.tol_ktratio = 1e-10
    s.max_iter = 400
    sol = clarabel.DefaultSolver(sp.csc_matrix(np.triu(P)), q, A, b, cones, s).solve()
    if str(sol.status) != "Solved":
        raise ReferenceFailed(str(sol.status))
    return np.array(sol.x)


INF = np.inf


# ---------------------------------------------------------------------------
# random problems
# ---------------------------------------------------------------------------


def violation(v, lo, hi):
    return np.where(v > hi, v - hi, np.where(v < lo, v - lo, 0.0))


def random_problem(rng, kind):
    """levels: list of (J, lo, hi, damping). Mixed: lo == hi rows are equalities."""
    n = int(rng.integers(2, 8))
    p = int(rng.integers(1, 5))
    levels = []
    x_ref = rng.normal(size=n)  # a point used to place some bounds exactly (degenerate cases)
    for _k in range(p):
        m = int(rng.integers(1, 6))
        if kind == "rankdef" and m >= 2:
            J = rng.normal(size=(m, 1)) @ rng.normal(size=(1, n)) + (rng.normal(size=(m, 2)) @ rng.normal(size=(2, n)))
        else:
            J = rng.normal(size=(m, n))
        if kind == "degenerate" and m >= 2:
            J[1] = J[0] * rng.uniform(0.5, 2.0)  # a repeated (scaled) row
        if kind == "unit":
            J /= np.linalg.norm(J, axis=1, keepdims=True)
        v = J @ x_ref
        lo = np.full(m, -INF)
        hi = np.full(m, INF)
        for i in range(m):
            c = rng.integers(0, 5)
            width = rng.uniform(0.1, 2.0)
            centre = v[i] + rng.normal() * (0.3 if kind == "feasible" else 2.0)
            if kind == "degenerate" and rng.random() < 0.5:
                centre = v[i]  # bounds through a common point
            if c == 0:  # equality
                lo[i] = hi[i] = centre
            elif c == 1:
                lo[i] = centre
            elif c == 2:
                hi[i] = centre
            else:
                lo[i], hi[i] = centre - width, centre + width
                if kind == "degenerate" and rng.random() < 0.5:
                    lo[i], hi[i] = centre, centre + width
        if kind == "feasible":  # make the whole stack feasible at x_ref
            lo = np.minimum(lo, v)
            hi = np.maximum(hi, v)
            eq = lo == hi
            lo[eq] = hi[eq] = v[eq]
        damping = float(rng.choice([0.1, 0.5, 1.0])) if kind == "damped" else 0.0
        levels.append((J, lo, hi, damping))
    return levels


def to_ts(levels):
    return [ts.Level(J, damping=lam, lower=lo, upper=hi) for J, lo, hi, lam in levels]


# ---------------------------------------------------------------------------
# lexicographic reference: a sequence of QPs (cvxopt)
# ---------------------------------------------------------------------------

CLASSIFY = 1e-6  # the reference's own "nonzero slack" cut


def orth_rows(A, x):
    """An orthonormal basis B of the row space of A and the values B x (fixed rows)."""
    if A.shape[0] == 0:
        return A, np.zeros(0)
    u, s, vt = np.linalg.svd(A, full_matrices=False)
    keep = s > 1e-9 * max(1.0, s.max())
    B = vt[keep]
    return B, B @ x


def qp(n, m, P_x, q_x, Aeq, beq, G, h):
    """min ½ zᵀ P z + qᵀ z over z = (x, w) with w only in ½‖w‖²."""
    nz = n + m
    P = np.zeros((nz, nz))
    P[:n, :n] = P_x
    P[n:, n:] = np.eye(m)
    q = np.zeros(nz)
    q[:n] = q_x
    return clarabel_qp(P, q, Aeq, np.asarray(beq, float).reshape(-1), G, np.asarray(h, float).reshape(-1))


def reference(levels):
    n = levels[0][0].shape[1]
    fixed_A = np.zeros((0, n))
    fixed_x = np.zeros(n)
    ineq: list[tuple[np.ndarray, float, float]] = []  # (row, lo, hi)
    x = np.zeros(n)
    slacks = []
    eps = 0.0
    for J, lo, hi, lam in levels:
        m = J.shape[0]
        B, bv = orth_rows(fixed_A, fixed_x)
        Aeq: Any
        G: Any
        Aeq, beq, G, h = [], [], [], []
        for row, v in zip(B, bv):
            Aeq.append(np.concatenate([row, np.zeros(m)]))
            beq.append(v)
        for row, l, u in ineq:
            if u < INF:
                G.append(np.concatenate([row, np.zeros(m)]))
                h.append(u)
            if l > -INF:
                G.append(np.concatenate([-row, np.zeros(m)]))
                h.append(-l)
        for i in range(m):
            e = np.zeros(m)
            e[i] = 1.0
            if lo[i] == hi[i]:
                Aeq.append(np.concatenate([J[i], -e]))
                beq.append(lo[i])
                continue
            if hi[i] < INF:
                G.append(np.concatenate([J[i], -e]))
                h.append(hi[i])
            if lo[i] > -INF:
                G.append(np.concatenate([-J[i], e]))
                h.append(-lo[i])
        Aeq = np.array(Aeq).reshape(-1, n + m)
        G = np.array(G).reshape(-1, n + m)
        P_x = (lam**2 + eps) * np.eye(n)
        z = qp(n, m, P_x, -(lam**2) * x, Aeq, np.array(beq), G, np.array(h))
        x = z[:n]
        w = violation(J @ x, lo, hi)
        slacks.append(w)
        # what the levels below keep
        new_fixed = []
        for i in range(m):
            if lo[i] == hi[i] or abs(w[i]) > CLASSIFY:
                new_fixed.append(J[i])
            elif lo[i] > -INF or hi[i] < INF:
                ineq.append((J[i], lo[i], hi[i]))
        if new_fixed:
            fixed_A = np.vstack([fixed_A, np.array(new_fixed)])
        fixed_x = x
    # the smallest norm among the optima
    B, bv = orth_rows(fixed_A, fixed_x)
    G, h = [], []
    for row, l, u in ineq:
        if u < INF:
            G.append(row)
            h.append(u)
        if l > -INF:
            G.append(-row)
            h.append(-l)
    G = np.array(G).reshape(-1, n)
    x = clarabel_qp(np.eye(n), np.zeros(n), B.reshape(-1, n), bv, G, np.asarray(h, float).reshape(-1))
    return x, slacks


def well_separated(slacks):
    """Slacks either clearly zero or clearly nonzero: otherwise two correct solvers may
    legitimately classify a row differently (such draws are re-drawn)."""
    return all(np.all((np.abs(w) < 1e-9) | (np.abs(w) > 1e-4)) for w in slacks)


# ---------------------------------------------------------------------------
# KKT certificate per level (undamped)
# ---------------------------------------------------------------------------


def kkt_residuals(levels, x, tol_active=1e-8):
    """For each level and the final min-norm problem: the smallest ‖∇f_k + Σ ν_i c_i‖ over
    multipliers of the rows above (free sign for fixed rows, signed for bound rows active at
    x), relative to max(1, ‖∇f_k‖); and the largest bound violation of zero-slack rows above."""
    n = x.size
    fixed: list[Any] = []  # fixed rows; (row, side) of zero-slack inequality rows active at x
    bound: list[Any] = []
    out: list[Any] = []
    worst_feas = 0.0
    zero_rows: list[Any] = []
    for J, lo, hi, _ in levels + [(np.eye(n), np.full(n, 0.0), np.full(n, 0.0), 0.0)]:
        final = len(out) == len(levels)
        v = J @ x
        w = violation(v, lo, hi)
        grad = x if final else J.T @ w
        cols = [r for r in fixed] + [s * r for r, s in bound]
        if cols:
            M = np.array(cols).T
            lb = np.concatenate([np.full(len(fixed), -INF), np.zeros(len(bound))])
            # ∇f + Σ ν c = 0 with ν_upper >= 0: write c_lower = −c so every bound multiplier is >= 0
            res = lsq_linear(M, -grad, bounds=(lb, np.full(M.shape[1], INF)), method="bvls", tol=1e-14)
            r = np.linalg.norm(M @ res.x + grad)
        else:
            r = np.linalg.norm(grad)
        out.append(r / max(1.0, float(np.linalg.norm(grad))))
        if final:
            break
        for row, l, u in zero_rows:
            val = row @ x
            worst_feas = max(worst_feas, val - u, l - val)
        for i in range(J.shape[0]):
            scale = max(1.0, abs(lo[i]) if lo[i] > -INF else 1.0, abs(hi[i]) if hi[i] < INF else 1.0)
            if lo[i] == hi[i] or abs(w[i]) > 1e-7 * scale:
                fixed.append(J[i])
            elif lo[i] > -INF or hi[i] < INF:
                zero_rows.append((J[i], lo[i], hi[i]))
                if hi[i] < INF and v[i] >= hi[i] - tol_active * scale:
                    bound.append((J[i], 1.0))
                if lo[i] > -INF and v[i] <= lo[i] + tol_active * scale:
                    bound.append((J[i], -1.0))
    return out, worst_feas


# ---------------------------------------------------------------------------
# tests
# ---------------------------------------------------------------------------

KINDS = ["feasible", "infeasible", "degenerate", "rankdef", "mixed", "damped"]


def draws(kind, count, seed):
    rng = np.random.default_rng(seed)
    out: list[Any] = []
    tries = 0
    while len(out) < count and tries < 20 * count:
        tries += 1
        levels = random_problem(rng, "infeasible" if kind == "mixed" else kind)
        try:
            ref_x, ref_w = reference(levels)
        except ReferenceFailed:
            continue  # the interior-point reference gave up (near-degenerate draw): re-drawn
        if kind != "damped" and not well_separated(ref_w):
            continue
        out.append((levels, ref_x, ref_w))
    assert len(out) == count, (kind, len(out), tries)
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_agrees_with_lexicographic_qp_reference(kind):
    for levels, ref_x, ref_w in draws(kind, 50, seed=KINDS.index(kind)):
        res = ts.solve_hierarchy(to_ts(levels))
        for k, (rep, w) in enumerate(zip(res.levels, ref_w)):
            assert not rep.hit_cap
            assert abs(rep.slack_norm - np.linalg.norm(w)) <= 1e-6 * (1 + np.linalg.norm(w)), (kind, k)
            # strict priority: the levels below do not change this level's violation
            assert abs(rep.residual - rep.slack_norm) <= 1e-9 * (1 + rep.slack_norm), (kind, k)
        scale = 1 + np.linalg.norm(ref_x)
        tol = 1e-5 if kind == "damped" else 1e-5
        assert np.linalg.norm(res.qdot - ref_x) <= tol * scale, (kind, res.qdot, ref_x)


@pytest.mark.parametrize("kind", ["feasible", "infeasible", "degenerate", "rankdef"])
def test_kkt_per_level(kind):
    rng = np.random.default_rng(100 + KINDS.index(kind))
    for _ in range(50):
        levels = random_problem(rng, kind)
        res = ts.solve_hierarchy(to_ts(levels))
        kkt, feas = kkt_residuals(levels, res.qdot)
        assert max(kkt) <= 1e-8, (kind, kkt)
        assert feas <= 1e-9, (kind, feas)
        for rep in res.levels:
            assert abs(rep.residual - rep.slack_norm) <= 1e-9 * (1 + rep.slack_norm)


def test_equality_levels_given_as_bounds_match_the_equality_path():
    rng = np.random.default_rng(7)
    for _ in range(100):
        n = int(rng.integers(2, 9))
        eq, bd = [], []
        for _k in range(int(rng.integers(1, 5))):
            m = int(rng.integers(1, 5))
            J = rng.normal(size=(m, n))
            if m > 1 and rng.random() < 0.3:
                J[-1] = J[0]
            r = rng.normal(size=m)
            lam = float(rng.choice([0.0, 0.0, 0.3]))
            eq.append(ts.Level(J, r, lam))
            bd.append(ts.Level(J, damping=lam, lower=r, upper=r))
        a, b = ts.solve_hierarchy(eq), ts.solve_hierarchy(bd)
        assert np.allclose(a.qdot, b.qdot, atol=1e-12, rtol=0)
        for ra, rb in zip(a.levels, b.levels):
            assert ra.rank == rb.rank and ra.rows == rb.rows
            assert abs(ra.residual - rb.residual) <= 1e-12


def test_closed_forms():
    # one speed limit (x ≤ 0.5) over a goal (1, 1): the goal is met where the limit allows
    r = ts.solve_hierarchy([ts.Level(np.array([[1.0, 0.0]]), upper=[0.5]), ts.Level(np.eye(2), [1.0, 1.0])])
    assert np.allclose(r.qdot, [0.5, 1.0], atol=1e-14)
    assert r.levels[0].active == [0] and r.levels[0].slack_norm == 0.0
    assert abs(r.levels[1].slack_norm - 0.5) < 1e-14
    # contradictory bounds x ≥ 1 and x ≤ 0 on one level: least violation, x = 0.5 for both
    r = ts.solve_hierarchy([ts.Level(np.array([[1.0, 0.0], [1.0, 0.0]]), lower=[1.0, -INF], upper=[INF, 0.0]),
                            ts.Level(np.eye(2), [5.0, 5.0])])
    assert np.allclose(r.qdot, [0.5, 5.0], atol=1e-14)
    assert abs(r.levels[0].slack_norm - np.sqrt(0.5)) < 1e-14
    # a violated upper bound with nonzero slack is an equality for the level below: the
    # goal on x cannot pull x further down than the top level's optimum
    r = ts.solve_hierarchy([ts.Level(np.array([[1.0, 1.0]]), lower=[2.0]),
                            ts.Level(np.array([[1.0, 0.0], [0.0, 1.0]]), upper=[0.5, 0.5]),
                            ts.Level(np.eye(2), [0.0, -3.0])])
    # level 2 infeasible given level 1: least violation of x ≤ .5, y ≤ .5 on x + y ≥ 2 is (1, 1)
    assert np.allclose(r.qdot, [1.0, 1.0], atol=1e-13)
    # no inequality binds: the smallest-norm solution (zero)
    r = ts.solve_hierarchy([ts.Level(np.eye(3), lower=[-1, -1, -1], upper=[1, 1, 1])])
    assert np.allclose(r.qdot, 0.0) and r.levels[0].active == []


def test_daqp_second_opinion_unit_rows():
    daqp = pytest.importorskip("daqp")
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(200):
        levels = random_problem(rng, "unit")
        n = levels[0][0].shape[1]
        A = np.vstack([J for J, *_ in levels])
        lo = np.concatenate([lo for _, lo, _, _ in levels])
        hi = np.concatenate([hi for _, _, hi, _ in levels])
        sense = np.where(lo == hi, 5, 0).astype(np.intc)
        bp = np.concatenate([[0], np.cumsum([J.shape[0] for J, *_ in levels])]).astype(np.intc)
        bl = np.where(np.isinf(lo), -1e30, lo)
        bu = np.where(np.isinf(hi), 1e30, hi)
        x, _, ef, _ = daqp.solve(np.eye(n), np.zeros(n), np.ascontiguousarray(A), bu, bl, sense, break_points=bp)
        if ef <= 0:
            continue
        res = ts.solve_hierarchy(to_ts(levels))
        for k, (J, l, u, _) in enumerate(levels):
            wd = np.linalg.norm(violation(J @ np.asarray(x), l, u))
            assert abs(res.levels[k].residual - wd) <= 1e-4 * (1 + wd), (k, res.levels[k].residual, wd)
        compared += 1
    assert compared >= 150


def test_warm_start_and_iteration_cap():
    rng = np.random.default_rng(3)
    solver = ts.HierarchySolver()
    cold_iters = warm_iters = 0
    levels = random_problem(rng, "infeasible")
    for step in range(40):
        # a slowly moving problem, as from one control step to the next
        lv = [(J, lo + 0.01 * step, hi + 0.01 * step, lam) for J, lo, hi, lam in levels]
        warm = solver.solve(to_ts(lv))
        cold = ts.HierarchySolver().solve(to_ts(lv))
        assert np.allclose(warm.qdot, cold.qdot, atol=1e-10)
        if step:
            warm_iters += sum(r.iterations for r in warm.levels)
            cold_iters += sum(r.iterations for r in cold.levels)
    assert warm_iters <= cold_iters
    # a cap of one iteration: reported, finite, feasible for the levels above
    J = np.vstack([np.eye(4), -np.eye(4)])
    top = ts.Level(J, upper=np.ones(8))
    bottom = ts.Level(rng.normal(size=(4, 4)), 10 * rng.normal(size=4))
    capped = ts.HierarchySolver(max_iterations=1).solve([top, bottom])
    assert any(r.hit_cap for r in capped.levels)
    assert np.all(np.isfinite(capped.qdot)) and np.all(J @ capped.qdot <= 1 + 1e-12)


def test_bad_levels():
    J = np.eye(2)
    with pytest.raises(ts.errors.TeamstackError, match="either rate"):
        ts.Level(J, [0.0, 0.0], lower=[0.0, 0.0])
    with pytest.raises(ts.errors.TeamstackError, match="neither"):
        ts.Level(J)
    with pytest.raises(ts.errors.TeamstackError, match="upper: expected 2 values"):
        ts.solve_hierarchy([ts.Level(J, upper=[1.0])]) if False else ts.Level(J, upper=[1.0])
    with pytest.raises(ts.errors.TeamstackError, match="lower <= upper"):
        ts.Level(J, lower=[1.0, 0.0], upper=[0.0, 1.0])
    with pytest.raises(ts.errors.TeamstackError, match="nan"):
        ts.Level(J, lower=[np.nan, 0.0])


# ---------------------------------------------------------------------------
# the fast path's least-violation step (docs/design.md#fast-path)
# ---------------------------------------------------------------------------


def random_stack(rng, kind):
    """Inequality levels over one equality level of full column rank (the fast path's shape),
    then a bounded and an equality level below it. kind: infeasible / degenerate / rankdef."""
    n = int(rng.integers(2, 8))
    x_ref = rng.normal(size=n)
    levels = []
    for _k in range(int(rng.integers(1, 4))):
        m = int(rng.integers(1, 7))
        if kind == "rankdef" and m >= 2:
            r = int(rng.integers(1, min(m, n)))
            J = rng.normal(size=(m, r)) @ rng.normal(size=(r, n))
        else:
            J = rng.normal(size=(m, n))
        if kind == "degenerate" and m >= 2:
            J[1] = J[0] * rng.uniform(0.5, 2.0)
        v = J @ x_ref
        lo, hi = np.full(m, -INF), np.full(m, INF)
        for i in range(m):
            centre = v[i] + (0.0 if kind == "degenerate" and rng.random() < 0.5 else 2.0 * rng.normal())
            c = rng.integers(0, 3)
            if c == 0:
                lo[i] = centre
            elif c == 1:
                hi[i] = centre
            else:
                lo[i], hi[i] = centre - rng.uniform(0.05, 1.0), centre + rng.uniform(0.05, 1.0)
        levels.append((J, lo, hi, 0.0))
    Je = np.eye(n) if rng.random() < 0.5 else rng.normal(size=(n + int(rng.integers(0, 3)), n))
    r = 2 * rng.normal(size=Je.shape[0])
    levels.append((Je, r, r.copy(), 0.0))
    levels.append((rng.normal(size=(2, n)), np.array([-1.0, -INF]), np.array([1.0, 0.5]), 0.0))
    one = rng.normal(size=1)
    levels.append((rng.normal(size=(1, n)), one, one.copy(), 0.0))
    return levels


def has_slack(ref_w, levels):
    """Some inequality level above the first equality level has nonzero optimal slack."""
    for (_, lo, hi, _), w in zip(levels, ref_w):
        if np.any(lo == hi):
            return False
        if np.linalg.norm(w) > 1e-6:
            return True
    return False


@pytest.mark.parametrize("kind", ["infeasible", "degenerate", "rankdef"])
def test_least_violation_step_against_reference(kind):
    """Hundreds of stacks whose inequality levels have no common point: the fast path's
    least-violation step answers (asserted), agrees with the Clarabel lexicographic reference
    and the general path, and passes the KKT conditions of every level."""
    rng = np.random.default_rng(200 + ["infeasible", "degenerate", "rankdef"].index(kind))
    fast, general = ts.HierarchySolver(), ts.HierarchySolver(fast_path=False)
    answered = fell_back = drawn = 0
    tries = 0
    while drawn < 120 and tries < 2000:
        tries += 1
        levels = random_stack(rng, kind)
        try:
            ref_x, ref_w = reference(levels)
        except ReferenceFailed:
            continue
        if not well_separated(ref_w) or not has_slack(ref_w, levels):
            continue
        drawn += 1
        a, b = fast.solve(to_ts(levels)), general.solve(to_ts(levels))
        assert not a.fast_path_fallback or not a.fast_path
        if a.fast_path_fallback:
            fell_back += 1
            continue
        assert a.fast_path and a.least_violation, kind
        answered += 1
        for k, (ra, rb, w) in enumerate(zip(a.levels, b.levels, ref_w)):
            assert abs(ra.slack_norm - np.linalg.norm(w)) <= 1e-6 * (1 + np.linalg.norm(w)), (kind, k)
            assert abs(ra.residual - ra.slack_norm) <= 1e-9 * (1 + ra.slack_norm), (kind, k)  # strict priority
            assert abs(ra.slack_norm - rb.slack_norm) <= 1e-8 * (1 + rb.slack_norm), (kind, k)
            assert ra.rank == rb.rank and list(ra.active) == list(rb.active), (kind, k)
        assert np.linalg.norm(a.qdot - ref_x) <= 1e-5 * (1 + np.linalg.norm(ref_x)), kind
        assert np.linalg.norm(a.qdot - b.qdot) <= 1e-8 * (1 + np.linalg.norm(b.qdot)), kind
        kkt, feas = kkt_residuals(levels, a.qdot)
        assert max(kkt) <= 1e-8, (kind, kkt)
        assert feas <= 1e-9, (kind, feas)
    assert drawn == 120, (kind, drawn, tries)
    # the step must keep answering; the general path takes the rest (measured, of 120 draws:
    # 5 infeasible, 3 degenerate, 3 rank-deficient, HierarchyResult.fallback_reason naming
    # why, mostly a relaxed face that looks empty at every margin; before the face's limit of
    # a stalled proximal iteration, 3, 2 and 4; before the feasibility probe and the further
    # rounds of proximal steps of an uncertified level, 3, 3 and 12, mostly levels whose least
    # violation was not certified within one round of steps; before the round-off rules of
    # SparseQP's Farkas test and the relaxation margin, 20, 10 and 19: the relaxed rows' face
    # looked empty)
    assert answered >= 0.95 * drawn, (kind, answered, fell_back)


def crowd_levels(N, seed=0, frac=0.45, vmax=0.5, gamma=2.0, ds=0.35, sides=8):
    """The antipodal crowd of bench/bench_inequality.py at 45 % of straight-line paths (the
    robots overlap): octagon speed limits, unit-norm pair barriers, goals."""
    rng = np.random.default_rng(seed)
    R = max(1.0, N * 0.35 / np.pi)
    th = 2 * np.pi * np.arange(N) / N
    start = R * np.c_[np.cos(th), np.sin(th)]
    p = start + frac * (-2 * start) + 0.05 * R / N * rng.normal(size=(N, 2))
    Js, us, Jb, lows = crowd_rows(p, vmax, gamma, ds, sides)
    goal = (-start - p).ravel()
    return [(Js, np.full(len(us), -INF), us, 0.0), (Jb, lows, np.full(len(lows), INF), 0.0),
            (np.eye(2 * N), goal, goal.copy(), 0.0)]


@pytest.mark.parametrize("N", [10, 30])
def test_least_violation_step_on_the_crowd(N):
    """The overlapping crowd (barriers cannot all hold within the speed limits): answered by
    the least-violation step, equal to the Clarabel reference and the general path, KKT per
    level; warm (prepared, bounds moving) solves keep using it."""
    levels = crowd_levels(N)
    ref_x, ref_w = reference(levels)
    a = ts.HierarchySolver().solve(to_ts(levels))
    b = ts.HierarchySolver(fast_path=False).solve(to_ts(levels))
    assert a.fast_path and a.least_violation and not a.fast_path_fallback
    assert a.levels[1].slack_norm > 1e-3  # the barrier level really is infeasible
    for ra, rb, w in zip(a.levels, b.levels, ref_w):
        assert abs(ra.slack_norm - np.linalg.norm(w)) <= 1e-6 * (1 + np.linalg.norm(w))
        assert abs(ra.slack_norm - rb.slack_norm) <= 1e-9 * (1 + rb.slack_norm)
        assert abs(ra.residual - ra.slack_norm) <= 1e-9 * (1 + ra.slack_norm)
        assert ra.rank == rb.rank and list(ra.active) == list(rb.active)
    assert np.linalg.norm(a.qdot - ref_x) <= 1e-5 * (1 + np.linalg.norm(ref_x))
    assert np.linalg.norm(a.qdot - b.qdot) <= 1e-9 * (1 + np.linalg.norm(b.qdot))
    kkt, feas = kkt_residuals(levels, a.qdot)
    assert max(kkt) <= 1e-8 and feas <= 1e-9
    # prepared levels, the barrier bounds and goals moving a little per step
    s = ts.HierarchySolver()
    s.prepare(to_ts(levels))
    rng = np.random.default_rng(N)
    for _ in range(5):
        lb = levels[1][1] + 1e-3 * rng.normal(size=levels[1][1].size)
        g = levels[2][1] + 1e-2 * rng.normal(size=levels[2][1].size)
        s.set_bounds(2, lower=lb)
        s.set_bounds(3, lower=g, upper=g)
        r = s.solve()
        lv = [levels[0], (levels[1][0], lb, levels[1][2], 0.0), (levels[2][0], g, g, 0.0)]
        c = ts.HierarchySolver(fast_path=False).solve(to_ts(lv))
        assert r.least_violation and np.linalg.norm(r.qdot - c.qdot) <= 1e-9 * (1 + np.linalg.norm(c.qdot))
        assert [x.rank for x in r.levels] == [x.rank for x in c.levels]


def test_least_violation_step_on_the_crowd_of_100():
    """The overlapping crowd at N = 100 (the relaxed rows' face holds many linearly dependent
    barrier rows, where round-off used to make it look empty and the cubic general path
    answered): the least-violation step answers, equal to the general path (slacks, ranks,
    active rows, q̇), DAQP's hierarchical mode agrees on every level's violation (unit-norm
    rows), and the KKT conditions hold per level."""
    levels = crowd_levels(100)
    a = ts.HierarchySolver().solve(to_ts(levels))
    assert a.fast_path and a.least_violation and not a.fast_path_fallback
    b = ts.HierarchySolver(fast_path=False).solve(to_ts(levels))
    assert a.levels[1].slack_norm > 1e-3
    for ra, rb in zip(a.levels, b.levels):
        assert abs(ra.slack_norm - rb.slack_norm) <= 1e-9 * (1 + rb.slack_norm)
        assert abs(ra.residual - ra.slack_norm) <= 1e-9 * (1 + ra.slack_norm)
        assert ra.rank == rb.rank and list(ra.active) == list(rb.active)
    assert np.linalg.norm(a.qdot - b.qdot) <= 1e-9 * (1 + np.linalg.norm(b.qdot))
    daqp = pytest.importorskip("daqp")
    A = np.vstack([J for J, *_ in levels])
    lo = np.concatenate([lo for _, lo, _, _ in levels])
    hi = np.concatenate([hi for _, _, hi, _ in levels])
    n = A.shape[1]
    sense = np.where(lo == hi, 5, 0).astype(np.intc)
    bp = np.concatenate([[0], np.cumsum([J.shape[0] for J, *_ in levels])]).astype(np.intc)
    x, _, ef, _ = daqp.solve(np.eye(n), np.zeros(n), np.ascontiguousarray(A), np.where(np.isinf(hi), 1e30, hi),
                             np.where(np.isinf(lo), -1e30, lo), sense, break_points=bp)
    assert ef > 0
    for k, (J, l, u, _) in enumerate(levels):
        wd = np.linalg.norm(violation(J @ np.asarray(x), l, u))
        assert abs(a.levels[k].residual - wd) <= 1e-6 * (1 + wd), (k, a.levels[k].residual, wd)
    kkt, feas = kkt_residuals(levels, a.qdot)
    assert max(kkt) <= 1e-8 and feas <= 1e-9
