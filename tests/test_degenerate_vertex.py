"""The general lexicographic path at a degenerate vertex: more rows of the levels above
through the answer than it has dimensions (16 velocities, 16 rows held, one more at its
bound within the rank tolerance of their span). Recorded from the moving crowd of
tests/test_warm_start.py (8 robots: the speed octagons, 29 barrier rows, the goals); the
general path used to take that row, leave it out as dependent, and be blocked by it again
at a zero step until its iteration cap, 1.1e-4 short of the optimum.

The reference is the goal level's QP's KKT conditions checked here (scipy's NNLS for the
multipliers of the rows at their bounds) and DAQP on the same QP (levels 1 and 2 hold
without slack, so the goal level is one strictly convex QP)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.optimize import nnls

import teamstack as ts

DATA = Path(__file__).resolve().parent / "data" / "degenerate_vertex.npz"


def load():
    d = np.load(DATA)
    levels = [ts.Level(d["J1"], upper=d["up1"]), ts.Level(d["J2"], lower=d["lo2"], upper=d["up2"]),
              ts.Level(np.eye(len(d["r3"])), d["r3"])]
    # every finite bound as a row of G q̇ <= h
    lo, up = d["lo2"], d["up2"]
    G = np.vstack([d["J1"], d["J2"][np.isfinite(up)], -d["J2"][np.isfinite(lo)]])
    h = np.concatenate([d["up1"], up[np.isfinite(up)], -lo[np.isfinite(lo)]])
    return levels, G, h, d["r3"]


def kkt_stationarity(x, G, h, target):
    held = np.where(G @ x - h > -1e-9)[0]
    _, res = nnls(G[held].T, -(x - target))  # −∇f = Gᵀ λ, λ >= 0 on the rows at their bounds
    return float((G @ x - h).max()), res


def test_general_path_leaves_the_degenerate_vertex():
    levels, G, h, target = load()
    general = ts.HierarchySolver(fast_path=False).solve(levels)
    assert not any(lv.hit_cap for lv in general.levels), [lv.iterations for lv in general.levels]
    viol, stat = kkt_stationarity(general.qdot, G, h, target)
    assert viol <= 1e-12 and stat <= 1e-12, (viol, stat)
    fast = ts.HierarchySolver().solve(levels)
    assert np.abs(general.qdot - fast.qdot).max() <= 1e-12
    import daqp  # noqa: PLC0415

    n = len(target)
    x, _, exitflag, _ = daqp.solve(np.eye(n), -target, G, h, np.full(len(h), -1e30), np.zeros(len(h), dtype=np.int32))
    assert exitflag == 1
    assert np.abs(general.qdot - x).max() <= 1e-10
