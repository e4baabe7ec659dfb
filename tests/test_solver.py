"""Strict-priority hierarchy (docs/design.md#hierarchy) against an independent reference.

The reference below is written differently from the library: for level k it
takes an orthonormal basis N_{k−1} of the null space of the *stacked*
Jacobians of all levels above from a numpy SVD (no projector recursion, no QR),
forms J̄_k = J_k N N^T, and applies either the damped pseudo-inverse
J̄^T (J̄ J̄^T + λ² I)^{-1} (np.linalg.solve) or an SVD pseudo-inverse with a
relative cut.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from conftest import hierarchy_reference  # the shared numpy reference of the strict hierarchy
import teamstack as ts

TOL = 1e-9
# singular values of the reference counted as zero: below max(ABS_CUT, REL_CUT * s_max)
ABS_CUT = 1e-11
REL_CUT = 1e-9
# generated problems must have every singular value either below ZERO_BAND (numerically
# zero, e.g. a dependent row) or above GAP_BAND * s_max (clearly nonzero); otherwise two
# correct algorithms may legitimately disagree on the rank, so such draws are re-drawn.
ZERO_BAND = 1e-12
GAP_BAND = 1e-3


# ---------------------------------------------------------------------------
# independent reference
# ---------------------------------------------------------------------------


def cut(s):
    return max(ABS_CUT, REL_CUT * s.max()) if s.size else ABS_CUT


def reference(levels):
    """levels: list of (J (m, n), rate (m,), damping). Returns qdot, ranks, J̄s (tests/conftest.py)."""
    r = hierarchy_reference(levels, abs_tol=ABS_CUT, rel_tol=REL_CUT)
    return r.qdot, r.ranks, r.jbars


def well_separated(levels, jbars):
    mats = list(jbars)
    n = levels[0][0].shape[1]
    stacked = np.zeros((0, n))
    for J, _, _ in levels:
        stacked = np.vstack([stacked, J])
        mats.append(stacked)
    for A in mats:
        if A.shape[0] == 0:
            continue
        s = np.linalg.svd(A, compute_uv=False)
        if s.max() < ZERO_BAND:
            continue
        grey = (s > ZERO_BAND) & (s < GAP_BAND * max(s.max(), 1.0))
        if np.any(grey):
            return False
    return True


def to_levels(levels):
    return [ts.Level(J, r, damping=lam) for J, r, lam in levels]


# ---------------------------------------------------------------------------
# random problems
# ---------------------------------------------------------------------------

FEATURES = ("dependent_row", "conflict", "overfull", "empty", "zero_row", "damped", "undamped")


def draw_problem(rng, damped=None):
    n = int(rng.integers(2, 13))
    p = int(rng.integers(1, 7))
    feats = set()
    levels = []
    previous_rows: list[Any] = []
    used = 0  # rows so far (upper bound on the rank used)
    for _ in range(p):
        if rng.random() < 0.15:
            m = 0
        else:
            m = int(rng.integers(1, max(2, n // 2 + 2)))
        J = rng.standard_normal((m, n)) * rng.uniform(0.3, 3.0, (m, 1))
        rate = rng.standard_normal(m)
        rows = [J[i] for i in range(m)]
        rates = list(rate)
        if m >= 2 and rng.random() < 0.3:  # a row that is a combination of others
            c = rng.standard_normal(m)
            rows.append(c @ J)
            rates.append(c @ rate if rng.random() < 0.5 else rng.standard_normal())
            feats.add("dependent_row")
        if previous_rows and rng.random() < 0.3:  # same row as a higher level, other rate
            rows.append(previous_rows[int(rng.integers(len(previous_rows)))].copy())
            rates.append(rng.standard_normal() + 3.0)
            feats.add("conflict")
        if rng.random() < 0.15:
            rows.append(np.zeros(n))
            rates.append(rng.standard_normal())
            feats.add("zero_row")
        if rows:
            order = rng.permutation(len(rows))
            J = np.array(rows)[order]
            rate = np.array(rates)[order]
        else:
            J = np.zeros((0, n))
            rate = np.zeros(0)
            feats.add("empty")
        if J.shape[0] > max(0, n - used) and J.shape[0] > 0:
            feats.add("overfull")
        used += J.shape[0]
        use_damping = (rng.random() < 0.5) if damped is None else damped
        lam = float(rng.uniform(0.01, 0.5)) if use_damping else 0.0
        feats.add("damped" if lam > 0 else "undamped")
        levels.append((J, rate, lam))
        previous_rows.extend(J[i] for i in range(J.shape[0]) if np.any(J[i] != 0))
    return levels, feats


def problems(seed, count, damped=None):
    rng = np.random.default_rng(seed)
    out: list[Any] = []
    rejected = 0
    while len(out) < count:
        levels, feats = draw_problem(rng, damped)
        ref = reference(levels)
        if not well_separated(levels, ref[2]):
            rejected += 1
            continue
        out.append((levels, feats, ref))
    assert rejected < count // 2, f"too many ill-separated draws ({rejected})"
    return out


# ---------------------------------------------------------------------------
# comparison with the reference
# ---------------------------------------------------------------------------


def test_matches_reference_on_random_problems():
    probs = problems(seed=20240601, count=300)
    counts = dict.fromkeys(FEATURES, 0)
    for levels, feats, (qref, ranks, _) in probs:
        for f in feats:
            counts[f] += 1
        sol = ts.solve_hierarchy(to_levels(levels))
        scale = 1.0 + np.linalg.norm(qref)
        assert sol.qdot.shape == qref.shape
        err = np.linalg.norm(sol.qdot - qref)
        assert err <= TOL * scale, (err, [(J.shape, lam) for J, _, lam in levels])
        assert len(sol.levels) == len(levels)
        for k, (J, rate, _lam) in enumerate(levels):
            rep = sol.levels[k]
            assert rep.rows == J.shape[0]
            assert rep.rank == ranks[k], (k, rep.rank, ranks[k])
            # residual is the one of the returned q̇ ...
            assert rep.residual == pytest.approx(np.linalg.norm(J @ sol.qdot - rate), rel=1e-12, abs=1e-12)
            # ... and equal to the reference's
            assert abs(rep.residual - np.linalg.norm(J @ qref - rate)) <= TOL * scale * (1 + np.abs(J).max(initial=0))
    for f in FEATURES:
        assert counts[f] >= 10, (f, counts)


def test_dimensions_covered():
    probs = problems(seed=11, count=200)
    ns = {levels[0][0].shape[1] for levels, _, _ in probs}
    ps = {len(levels) for levels, _, _ in probs}
    assert ns == set(range(2, 13))
    assert ps == set(range(1, 7))
    for levels, _, (qref, _, _) in probs:
        sol = ts.solve_hierarchy(to_levels(levels))
        assert np.linalg.norm(sol.qdot - qref) <= TOL * (1 + np.linalg.norm(qref))


def test_hand_made_conflict():
    # level 1: x = 1; level 2: x = 5 (conflict) and y = 2
    levels = [
        (np.array([[1.0, 0.0]]), np.array([1.0]), 0.0),
        (np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([5.0, 2.0]), 0.0),
    ]
    sol = ts.solve_hierarchy(to_levels(levels))
    np.testing.assert_allclose(sol.qdot, [1.0, 2.0], atol=1e-14)
    assert [L.rank for L in sol.levels] == [1, 1]
    assert sol.levels[0].residual == pytest.approx(0.0, abs=1e-14)
    assert sol.levels[1].residual == pytest.approx(4.0, abs=1e-13)


def test_all_zero_and_empty_levels_change_nothing():
    rng = np.random.default_rng(3)
    for _ in range(30):
        n = int(rng.integers(2, 9))
        A = (rng.standard_normal((2, n)), rng.standard_normal(2), 0.0)
        B = (rng.standard_normal((1, n)), rng.standard_normal(1), 0.0)
        empty = (np.zeros((0, n)), np.zeros(0), 0.0)
        zero = (np.zeros((3, n)), rng.standard_normal(3), 0.0)
        base = ts.solve_hierarchy(to_levels([A, B]))
        for extra in ([A, empty, B], [empty, A, B], [A, zero, B], [A, B, empty], [zero, A, B]):
            sol = ts.solve_hierarchy(to_levels(extra))
            np.testing.assert_allclose(sol.qdot, base.qdot, rtol=1e-12, atol=1e-12)
            for (J, r, _), rep in zip(extra, sol.levels):
                if J.shape[0] == 0 or not np.any(J):
                    assert rep.rank == 0
                    assert rep.residual == pytest.approx(np.linalg.norm(r), rel=1e-12, abs=0)


# ---------------------------------------------------------------------------
# properties of the strict hierarchy
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("damped", [False, True])
def test_lower_levels_never_change_higher_residuals(damped):
    for levels, _, _ in problems(seed=77 + damped, count=120, damped=damped):
        full = ts.solve_hierarchy(to_levels(levels))
        for k in range(1, len(levels)):
            part = ts.solve_hierarchy(to_levels(levels[:k]))
            for i in range(k):
                assert abs(part.levels[i].residual - full.levels[i].residual) <= TOL * (
                    1 + part.levels[i].residual
                ), (k, i, part.levels[i].residual, full.levels[i].residual)
                assert part.levels[i].rank == full.levels[i].rank


def test_feasible_top_level_has_zero_residual():
    rng = np.random.default_rng(5)
    for _ in range(100):
        n = int(rng.integers(2, 13))
        m = int(rng.integers(1, n + 1))
        J = rng.standard_normal((m, n))
        if np.linalg.svd(J, compute_uv=False).min() < 1e-3:
            continue
        rate = rng.standard_normal(m) * 10
        lower: list[tuple[np.ndarray, Any, float]]
        lower = [(rng.standard_normal((int(rng.integers(0, 5)), n)), None, 0.0) for _ in range(int(rng.integers(0, 4)))]
        lower = [(Jl, rng.standard_normal(Jl.shape[0]), 0.0) for Jl, _, _ in lower]
        sol = ts.solve_hierarchy(to_levels([(J, rate, 0.0)] + lower))
        assert sol.levels[0].rank == m
        assert sol.levels[0].residual <= 1e-10 * (1 + np.linalg.norm(rate))


def test_independent_levels_all_satisfied():
    """When the stacked Jacobian has full row rank every level is met exactly."""
    rng = np.random.default_rng(6)
    for _ in range(50):
        n = int(rng.integers(3, 13))
        sizes: list[int] = []
        left = n
        while left > 0 and len(sizes) < 6:
            m = int(rng.integers(1, left + 1))
            sizes.append(m)
            left -= m
        levels = [(rng.standard_normal((m, n)), rng.standard_normal(m), 0.0) for m in sizes]
        if np.linalg.svd(np.vstack([J for J, _, _ in levels]), compute_uv=False).min() < 1e-3:
            continue
        sol = ts.solve_hierarchy(to_levels(levels))
        for (J, r, _), rep in zip(levels, sol.levels):
            assert rep.rank == J.shape[0]
            assert rep.residual <= 1e-9 * (1 + np.linalg.norm(r))


def test_damping_does_not_increase_norm_single_level():
    rng = np.random.default_rng(8)
    for _ in range(100):
        n = int(rng.integers(2, 13))
        m = int(rng.integers(1, 8))
        J = rng.standard_normal((m, n))
        if m >= 2 and rng.random() < 0.4:
            J[-1] = rng.standard_normal(m - 1) @ J[:-1]  # rank deficient
        rate = rng.standard_normal(m)
        plain = ts.solve_hierarchy([ts.Level(J, rate)]).qdot
        previous = np.linalg.norm(plain)
        for lam in (1e-3, 0.05, 0.3, 1.0, 5.0):
            damped = ts.solve_hierarchy([ts.Level(J, rate, damping=lam)]).qdot
            nd = np.linalg.norm(damped)
            assert nd <= np.linalg.norm(plain) * (1 + 1e-12) + 1e-14
            assert nd <= previous * (1 + 1e-12) + 1e-14  # monotone in λ
            previous = nd
            # damped least squares through the SVD (stable also for small λ); the
            # numerically-zero singular value of a dependent row is dropped, as s/(s²+λ²)
            # of a rounding-level s would otherwise dominate for small λ
            u, s, vt = np.linalg.svd(J, full_matrices=False)
            w = np.where(s > cut(s), s / (s * s + lam * lam), 0.0)
            ref = vt.T @ (w * (u.T @ rate))
            np.testing.assert_allclose(damped, ref, rtol=1e-9, atol=1e-9)


def test_tiny_damping_tends_to_pseudo_inverse():
    rng = np.random.default_rng(9)
    J = rng.standard_normal((3, 6))
    rate = rng.standard_normal(3)
    plain = ts.solve_hierarchy([ts.Level(J, rate)]).qdot
    tiny = ts.solve_hierarchy([ts.Level(J, rate, damping=1e-7)]).qdot
    np.testing.assert_allclose(tiny, plain, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(plain, np.linalg.pinv(J) @ rate, rtol=1e-10, atol=1e-12)


def test_rank_tolerance_parameter():
    # The rank rule is per row: a row counts as dependent when what is left of it, off the
    # rows already taken, is below rank_tolerance x its own norm. Here the second row
    # differs from the first by 1e-6 of its norm.
    J = np.array([[1.0, 0.0, 0.0], [1.0, 1e-6, 0.0]])
    rate = np.array([1.0, 2.0])
    fine = ts.solve_hierarchy([ts.Level(J, rate)])
    coarse = ts.solve_hierarchy([ts.Level(J, rate)], rank_tolerance=1e-4)
    assert fine.levels[0].rank == 2
    np.testing.assert_allclose(J @ fine.qdot, rate, rtol=1e-8)
    assert coarse.levels[0].rank == 1
    # one direction kept: the least-squares optimum along it (either row gives ~ 1/sqrt(2))
    best = min(np.linalg.norm(J @ (v * ((J @ v) @ rate) / ((J @ v) @ (J @ v))) - rate)
               for v in (J[0] / np.linalg.norm(J[0]), J[1] / np.linalg.norm(J[1])))
    assert coarse.levels[0].residual == pytest.approx(best, rel=1e-6)
    assert np.linalg.norm(coarse.qdot) < 2.0  # no 1e6 blow-up along the cut direction


def test_rank_rule_is_per_row_and_scale_free():
    # A small but independent row keeps its rank whatever the scale of the others.
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1e-6, 0.0]])
    res = ts.solve_hierarchy([ts.Level(J, np.array([1.0, 1e-6]))], rank_tolerance=1e-4)
    assert res.levels[0].rank == 2
    np.testing.assert_allclose(res.qdot, [1.0, 1.0, 0.0], rtol=1e-10)


def test_workspace_reuse_between_calls_is_clean():
    """The solver keeps a workspace between calls: results must not depend on history."""
    rng = np.random.default_rng(10)
    probs = problems(seed=12, count=40)
    first = [ts.solve_hierarchy(to_levels(levels)).qdot.copy() for levels, _, _ in probs]
    order = rng.permutation(len(probs))
    for i in order:
        again = ts.solve_hierarchy(to_levels(probs[i][0])).qdot
        np.testing.assert_array_equal(again, first[i])


def test_memory_layout_of_inputs_does_not_matter():
    rng = np.random.default_rng(13)
    for _ in range(20):
        n = int(rng.integers(2, 10))
        J1 = rng.standard_normal((2, n))
        J2 = rng.standard_normal((3, n))
        r1, r2 = rng.standard_normal(2), rng.standard_normal(3)
        base = ts.solve_hierarchy([ts.Level(J1, r1), ts.Level(J2, r2, 0.1)]).qdot
        big = np.zeros((6, 2 * n))
        big[::2, ::2][:3] = J2
        strided = big[::2, ::2][:3]
        assert not strided.flags["C_CONTIGUOUS"]
        rate_strided = np.repeat(r2, 2)[::2]
        other = ts.solve_hierarchy(
            [ts.Level(np.asfortranarray(J1), list(r1)), ts.Level(strided, rate_strided, 0.1)]
        ).qdot
        np.testing.assert_array_equal(base, other)
        lvl = ts.Level(np.asfortranarray(J1), r1)
        np.testing.assert_array_equal(lvl.jacobian, J1)
        np.testing.assert_array_equal(lvl.rate, r1)
