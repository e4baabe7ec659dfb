"""The hierarchy solver's warm start along a moving sequence must never change the answer.

A control loop solves a slightly different problem at every step: barrier rows appear and
disappear (a row that cannot bind is left out), the rows that stay move, and nothing ties a
row of one step to a row of the next by its index. The fast path's QPs start from the rows
they held at the last solve, found by content (docs/design.md#fast-path, "Warm start"); any
start gives the same optimum, so every step is checked against the same problem solved by a
fresh solver and by the general lexicographic path (the independent reference of
tests/test_inequality.py), with the rows of each level in a random order at every step and
rows written in a form that looks like a held row but is not (negated, near-duplicates).

Problems as bench/bench_inequality.py builds them: per robot the 8 rows of the speed octagon
(level 1), barrier rows ė ≥ −γ e for the pairs that can bind (level 2), goals (level 3); the
robots start packed, overlapping (the barrier level has no common point: the least-violation
step), and are moved by the answers until they are apart (the plain QP).
"""

from __future__ import annotations

import numpy as np

import teamstack as ts
from conftest import crowd_rows  # the shared crowd rows (speed polygons, pair barriers)

VMAX, GAMMA, DS, SIDES = 0.5, 2.0, 0.35, 8


def crowd_levels(p, goals, rng, extra=False):
    N = len(p)
    Js, us, Jb, lb = crowd_rows(p, VMAX, GAMMA, DS, SIDES)
    ub = np.full(len(lb), np.inf)
    if extra and len(lb):
        # a held-looking row that is not one: a barrier row written negated (−a q̇ <= −lo),
        # and a near-duplicate of another with a slightly turned direction and looser bound
        k = rng.integers(len(lb))
        Jb = np.vstack([Jb, -Jb[k]])
        ub = np.append(ub, -lb[k])
        lb = np.append(lb, -np.inf)
        k = rng.integers(len(lb) - 1)
        turned = Jb[k] + 0.05 * rng.normal(size=2 * N) * (Jb[k] != 0)
        Jb = np.vstack([Jb, turned])
        lb = np.append(lb, lb[k] - 0.01)
        ub = np.append(ub, np.inf)
    ps, pb = rng.permutation(len(us)), rng.permutation(len(lb))
    return [ts.Level(Js[ps], upper=us[ps]), ts.Level(Jb[pb], lower=lb[pb], upper=ub[pb]),
            ts.Level(np.eye(2 * N), (goals - p).ravel())]


def start(N, seed):
    # robots packed in a disc of radius 0.12 (overlapping: the barrier level has no common
    # point within the speed limits), each going to the far side
    rng = np.random.default_rng(seed)
    r, th = 0.12 * np.sqrt(rng.random(N)), 2 * np.pi * rng.random(N)
    p = np.c_[r * np.cos(th), r * np.sin(th)]
    return p, -2.0 * p / np.linalg.norm(p, axis=1, keepdims=True), rng


def check_same(a, b, what):
    assert np.allclose(a.qdot, b.qdot, rtol=0, atol=1e-8), (what, np.abs(a.qdot - b.qdot).max())
    for la, lb in zip(a.levels, b.levels):
        assert abs(la.slack_norm - lb.slack_norm) <= 1e-8 * (1 + lb.slack_norm), what
        assert abs(la.residual - lb.residual) <= 1e-8 * (1 + lb.residual), what


def test_moving_crowd_warm_equals_fresh_and_general():
    p, goals, rng = start(8, 3)
    warm = ts.HierarchySolver()
    general = ts.HierarchySolver(fast_path=False)
    least = plain_qp = 0
    counts = set()
    for step in range(90):
        L = crowd_levels(p, goals, rng, extra=step % 3 == 0)
        a = warm.solve(L)
        check_same(a, ts.HierarchySolver().solve(L), f"warm vs fresh, step {step}")
        check_same(a, general.solve(L), f"warm vs general path, step {step}")
        check_same(ts.solve_hierarchy(L), a, f"solve_hierarchy vs warm solver, step {step}")
        least += a.least_violation
        plain_qp += a.fast_path and not a.least_violation
        counts.add(L[1].jacobian.shape[0])
        p = p + 0.033 * a.qdot.reshape(-1, 2)
    # the sequence covers what it is meant to: both fast-path routes, changing row counts
    assert least >= 8 and plain_qp >= 20 and len(counts) >= 8, (least, plain_qp, counts)


def test_rows_permuted_dropped_and_added_between_solves():
    # one configuration; between solves its levels' rows are shuffled, every other time a
    # third of the barrier rows dropped (the answer may change: the fresh solver and the
    # general path say what it must be) and now and then an unrelated row added
    p, goals, rng = start(6, 9)
    p = p + 0.2 * np.array([1.0, 0.0])  # an asymmetric jam
    warm = ts.HierarchySolver()
    general = ts.HierarchySolver(fast_path=False)
    base = crowd_levels(p, goals, rng)
    first = warm.solve(base)
    for trial in range(25):
        J, lo, hi = base[1].jacobian, base[1].lower, base[1].upper
        keep = rng.random(len(lo)) > (0.0 if trial % 2 == 0 else 0.33)
        Jn, lon, hin = J[keep], lo[keep], hi[keep]
        if trial % 3 == 2:  # an unrelated row of a pair that is far apart, loose bound
            r = np.zeros(J.shape[1])
            r[:2], r[-2:] = [0.6, 0.8], [-0.6, -0.8]
            Jn, lon, hin = np.vstack([Jn, r]), np.append(lon, -5.0), np.append(hin, np.inf)
        perm = rng.permutation(len(lon))
        sp = rng.permutation(base[0].jacobian.shape[0])
        L = [ts.Level(base[0].jacobian[sp], upper=base[0].upper[sp]),
             ts.Level(Jn[perm], lower=lon[perm], upper=hin[perm]), base[2]]
        a = warm.solve(L)
        check_same(a, ts.HierarchySolver().solve(L), f"trial {trial}")
        check_same(a, general.solve(L), f"trial {trial}: general path")
        if trial % 2 == 0 and trial % 3 != 2:  # the same problem, rows in another order
            check_same(a, first, f"trial {trial}: permuted rows, same answer")


def test_level_reads_every_array_form_alike():
    # Level reads C-contiguous float64 arrays in place (bindings/bind_solver.cpp) and converts
    # anything else: every form must give the same Jacobian and bounds, and bad values the
    # same refusals
    import pytest  # noqa: PLC0415

    from teamstack.errors import ShapeError, TeamstackError  # noqa: PLC0415

    rng = np.random.default_rng(5)
    J = rng.normal(size=(7, 4))
    lo, hi = -rng.random(7), rng.random(7)
    wide = np.repeat(J, 2, axis=1)
    forms = [J, np.asfortranarray(J), J.tolist(), wide[:, ::2], J.astype(">f8"), J.astype(np.float32)]
    for F in forms:
        want = np.asarray(F, dtype=np.float64)
        for L in (ts.Level(F, lower=lo, upper=hi), ts.Level(F, hi)):
            assert np.array_equal(L.jacobian, want)
        L = ts.Level(F, lower=list(lo), upper=hi.astype(">f8"))
        assert np.array_equal(L.lower, lo) and np.array_equal(L.upper, hi)
    bad = J.copy()
    bad[3, 2] = np.nan
    with pytest.raises(TeamstackError, match="jacobian"):
        ts.Level(bad, hi)
    with pytest.raises(TeamstackError, match="jacobian"):
        ts.Level(bad, lower=lo, upper=hi)
    for shape in [(28,), (7, 2, 2)]:
        with pytest.raises(ShapeError, match="jacobian"):
            ts.Level(J.reshape(shape), hi)
    with pytest.raises(ShapeError, match="lower"):
        ts.Level(J, lower=np.zeros((7, 1)), upper=hi)
