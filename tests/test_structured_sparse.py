"""The structured path's sparse components (docs/design.md#structure): a chain or crowd of
equality pair tasks (one component of many rows, each touching two robots) keeps its row
space as sparse rows with an LDLᵀ factor of their Gram matrix (also when some rows depend on
the others), a level of single-robot rows below it that fixes every robot is solved through
the sparse KKT system, and one that does not (goals on some robots) is stacked on it.

References: the dense path (``path="dense"``: a null-space basis over all columns), the
structured path with the sparse factorization switched off (``sparse_rows=0``), and the
numpy SVD hierarchy of tests/conftest.py. q̇ must agree to 1e-9 (times max(1, ‖q̇‖∞)) and
every level's rank must be the same, including rank-deficient stacks (a duplicated pair
task, a closed ring of robots on a line, goals on only some robots, a robot without a
goal while its goal ramps in), damped levels and global rows between the levels.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from conftest import hierarchy_reference
import teamstack as ts
from teamstack import tasks as T
from teamstack.gains import Constant

TOL = 1e-9


def _positions(n: int, rng: np.random.Generator, line: bool) -> np.ndarray:
    x = np.arange(n) * 0.3
    y = np.zeros(n) if line else rng.uniform(-0.1, 0.1, n)
    return np.column_stack([x + (0.0 if line else rng.uniform(-0.05, 0.05, n)), y])


class Stack:
    """A stack built identically for every controller: (factory, level, alpha, options)."""

    def __init__(self, n: int, levels: list[float]):
        self.n = n
        self.damping = levels
        self.items: list[tuple] = []

    def add(self, make, level: int, alpha: float = 1.0, **opts) -> None:
        self.items.append((make, level, alpha, opts, f"t{len(self.items)}"))

    def build(self, **copts) -> ts.Controller:
        c = ts.Controller(self.n, **copts)
        for d in self.damping:
            c.add_level(damping=d)
        for make, level, alpha, opts, name in self.items:
            c.add_task(make(name), level, gain=Constant(alpha), **opts)
        return c

    def reference(self, c: ts.Controller, q: np.ndarray, t: float):
        active = {s.name for s in c.status() if s.activation > 0.0}
        by_level: dict[int, list] = {}
        for make, level, alpha, _, name in self.items:
            if name not in active:
                continue
            task = make(name)
            by_level.setdefault(level, []).append((np.asarray(task.jacobian(q, t)),
                                                   -alpha * np.asarray(task.value(q, t))))
        levels = [(np.vstack([j for j, _ in by_level[k]]), np.concatenate([r for _, r in by_level[k]]),
                   self.damping[k - 1]) for k in sorted(by_level)]
        return hierarchy_reference(levels, 2 * self.n)


def _chain(n: int, rng: np.random.Generator, *, line: bool = False, ring: bool = False, duplicate: bool = False,
           goal_every: int = 1, damping: float = 0.0, mean: bool = False, circles: bool = False,
           pair_damping: float = 0.0) -> Stack:
    levels = [pair_damping, damping] + ([0.0] if mean else [])
    s = Stack(n, levels)
    for i in range(n - 1):
        s.add(lambda name, i=i: T.PairAvoidance(i, i + 1, 0.2, name=name), 1)
    if ring:
        s.add(lambda name: T.PairAvoidance(0, n - 1, 0.2, name=name), 1)
    if duplicate:
        s.add(lambda name: T.PairAvoidance(3, 4, 0.2, name=name), 1)
    goal_level = 3 if mean else 2
    if mean:
        s.add(lambda name: T.Mean((0.3 * n / 2, 0.5), name=name), 2)
    for i in range(0, n, goal_every):
        target = (0.3 * i + float(rng.uniform(-0.2, 0.2)), 1.0 + float(rng.uniform(-0.2, 0.2)))
        s.add(lambda name, i=i, target=target: T.Goal(i, target, name=name), goal_level, float(rng.uniform(0.5, 2)))
        if circles:
            s.add(lambda name, i=i: T.Circle(i, (0.3 * i, 2.0), 1.0, name=name), goal_level)
    return s


# case: (options, whether the chain is factored sparsely, whether the goals below use the KKT system)
CASES: dict[str, tuple[dict[str, Any], bool, bool]] = {
    "chain": (dict(), True, True),
    "chain on a line": (dict(line=True), True, True),
    "ring": (dict(ring=True), True, True),
    "ring on a line (rank-deficient)": (dict(ring=True, line=True), True, True),
    "duplicated pair task (rank-deficient)": (dict(duplicate=True), True, True),
    "goals on every other robot": (dict(goal_every=2), True, False),
    "damped goal level": (dict(damping=0.05), True, True),
    "damped pair level": (dict(pair_damping=0.1), True, True),
    "both levels damped": (dict(pair_damping=0.01, damping=0.3), True, True),
    "mean between pairs and goals": (dict(mean=True), True, False),
    "circles and goals on one level": (dict(circles=True), True, True),
}


def _compare(stack: Stack, q: np.ndarray, times, *, edits=None, check_reference=True, used=None) -> dict:
    ctrls = {"sparse": stack.build(path="structured"), "structured": stack.build(path="structured", sparse_rows=0),
             "dense": stack.build(path="dense")}
    assert ctrls["sparse"].sparse_rows == 32 and ctrls["structured"].sparse_rows == 0
    for c in ctrls.values():
        if edits:
            edits(c)
    ranks = {}
    for t in times:
        out = {k: np.asarray(c.step(t, q.ravel())).ravel() for k, c in ctrls.items()}
        scale = max(1.0, float(np.abs(out["dense"]).max()))
        for k in ("sparse", "structured"):
            np.testing.assert_allclose(out[k], out["dense"], rtol=0, atol=TOL * scale, err_msg=f"{k} at t={t}")
        ranks = {k: [lv.rank for lv in c.diagnostics.levels] for k, c in ctrls.items()}
        d = ctrls["sparse"].diagnostics
        if used is not None:
            assert (d.sparse_components > 0, d.kkt_components > 0) == used, (t, d.sparse_components, d.kkt_components)
        assert ctrls["structured"].diagnostics.sparse_components == 0
        assert ctrls["dense"].diagnostics.sparse_components == 0
        assert ranks["sparse"] == ranks["dense"] == ranks["structured"], (t, ranks)
        if check_reference and not any(s.in_transition for s in ctrls["dense"].status()):
            ref = stack.reference(ctrls["dense"], q, t)
            np.testing.assert_allclose(out["sparse"], ref.qdot, rtol=0, atol=TOL * scale)
            assert ranks["sparse"][:len(ref.ranks)] == ref.ranks
    return ranks


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("n", [40, 90])
def test_sparse_components_equal_dense_and_the_reference(case: str, n: int) -> None:
    rng = np.random.default_rng(hash((case, n)) % 2**32)
    opts, sparse, kkt = CASES[case]
    stack = _chain(n, rng, **opts)
    q = _positions(n, rng, opts.get("line", False))
    ranks = _compare(stack, q, [0.0, 0.5], used=(sparse, kkt))
    # the rank the levels must have, from the structure
    m1 = n - 1 + opts.get("ring", False) + opts.get("duplicate", False)
    dependent = int(opts.get("duplicate", False)) + int(opts.get("ring", False) and opts.get("line", False))
    assert ranks["dense"][0] == m1 - dependent


def test_goal_ramping_in_under_a_chain() -> None:
    """A goal in transition: the subset without it leaves its robot without a goal (not every
    robot fixed: the level below the chain is projected densely there), the full one has all."""
    n = 50
    rng = np.random.default_rng(7)
    stack = _chain(n, rng)
    q = _positions(n, rng, False)

    def edits(c):
        c.insert(T.Goal(10, (5.0, -1.0), name="late"), 2, 1.0, gain=Constant(1.0), duration=1.0)
        c.remove("t5", 1.0, duration=0.5)

    _compare(stack, q, [0.0, 1.3, 1.6, 2.5], edits=edits, check_reference=False)


def test_two_chains_and_free_robots_in_one_team() -> None:
    """Two chains (two groups) and robots with only a goal: each chain's sparse component and
    the goals below it, the free robots apart."""
    n = 100
    rng = np.random.default_rng(3)
    s = Stack(n, [0.0, 0.0])
    for i in list(range(0, 44)) + list(range(50, 94)):
        s.add(lambda name, i=i: T.PairAvoidance(i, i + 1, 0.2, name=name), 1)
    for i in range(n):
        s.add(lambda name, i=i: T.Goal(i, (0.3 * i, 1.0), name=name), 2)
    q = _positions(n, rng, False)
    _compare(s, q, [0.0, 0.2], used=(True, True))


def test_random_stacks_with_every_component_sparse() -> None:
    """The random instances of tests/test_structured.py (2-30 robots, 1-5 levels, local and
    global tasks in any order, damping, rank-deficient levels, groups, tasks in transition)
    with sparse_rows=1: every undamped component with sparse rows takes the sparse
    factorization when its pivots allow, and levels below it the KKT system when they fix
    every robot. q̇, ranks and residuals must equal the dense path's."""
    from test_structured import SEEDS, T_EDIT, Instance

    used = [0, 0]
    for seed in SEEDS:
        inst = Instance(seed)
        ctrls = {"sparse": inst.build(path="structured", sparse_rows=1), "dense": inst.build(path="dense")}
        for t in inst.times:
            if t == T_EDIT:
                for c in ctrls.values():
                    inst.apply_edits(c)
            out = {k: np.asarray(c.step(t, inst.q)).ravel() for k, c in ctrls.items()}
            d, dd = ctrls["sparse"].diagnostics, ctrls["dense"].diagnostics
            scale = max(1.0, float(np.abs(out["dense"]).max()))
            ctx = f"seed {seed}, N {inst.N}, t {t:.3f}, features {sorted(inst.features)}"
            assert float(np.abs(out["sparse"] - out["dense"]).max()) <= TOL * scale, ctx
            assert [lv.rank for lv in d.levels] == [lv.rank for lv in dd.levels], ctx
            np.testing.assert_allclose([lv.residual for lv in d.levels], [lv.residual for lv in dd.levels],
                                       rtol=0, atol=1e-8 * scale, err_msg=ctx)
            used[0] += d.sparse_components
            used[1] += d.kkt_components
    assert used[0] > 100 and used[1] > 10, used


def _rank_deficient_stack(seed: int) -> tuple[Stack, np.ndarray, int, dict]:
    """A random stack whose pair level has dependent rows: a chain (or a random tree) of pair
    tasks, some of them duplicated with another gain (inconsistent targets), extra pairs that
    close cycles among robots on a line (each cycle's rows sum to zero along the line), and
    optionally goals on a few robots above the pairs (a pair between two such robots projects
    to zero, a pair touching one of them to a single-robot row); goals (and circles) below on
    all or some robots; random damping of the pair level. Returns the stack, the positions,
    the number of dependent pair rows the structure implies (without the level above) and
    the features."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(34, 80))
    line = bool(rng.random() < 0.5)
    q = _positions(n, rng, line)
    feats = {"line": line, "above": bool(rng.random() < 0.3), "damped": bool(rng.random() < 0.4),
             "tree": bool(rng.random() < 0.3), "goal_every": int(rng.choice([1, 1, 1, 2])),
             "circles": bool(rng.random() < 0.2)}
    pair_damping = float(rng.choice([0.01, 0.1, 0.5])) if feats["damped"] else 0.0
    levels = ([0.0] if feats["above"] else []) + [pair_damping, float(rng.choice([0.0, 0.0, 0.05]))]
    s = Stack(n, levels)
    top = 2 if feats["above"] else 1
    if feats["above"]:
        for i in rng.choice(n, size=int(rng.integers(1, 4)), replace=False):
            s.add(lambda name, i=int(i): T.Goal(i, (0.3 * i, 0.5), name=name), 1, float(rng.uniform(0.5, 2)))
    if feats["tree"]:  # each robot paired with an earlier one (at most 4 apart): a tree
        edges = [(int(rng.integers(max(0, i - 4), i)), i) for i in range(1, n)]
    else:
        edges = [(i, i + 1) for i in range(n - 1)]
    dependent = 0
    for _ in range(int(rng.integers(1, 4))):  # duplicated pair tasks, another gain
        edges.append(edges[int(rng.integers(len(edges)))])
        dependent += 1
    if line:  # cycles closed on the line
        for _ in range(int(rng.integers(0, 4))):
            i = int(rng.integers(0, n - 3))
            j = int(rng.integers(i + 2, min(n, i + 12)))
            if (i, j) not in edges:
                edges.append((i, j))
                dependent += 1
    for a, b in edges:
        s.add(lambda name, a=a, b=b: T.PairAvoidance(a, b, 0.2, name=name), top, float(rng.uniform(0.5, 2)))
    for i in range(0, n, feats["goal_every"]):
        target = (0.3 * i + float(rng.uniform(-0.2, 0.2)), 1.0 + float(rng.uniform(-0.2, 0.2)))
        s.add(lambda name, i=i, target=target: T.Goal(i, target, name=name), top + 1, float(rng.uniform(0.5, 2)))
        if feats["circles"] and i % 3 == 0:
            s.add(lambda name, i=i: T.Circle(i, (0.3 * i, 2.0), 1.0, name=name), top + 1)
    return s, q, dependent, feats


RANK_DEFICIENT_SEEDS = list(range(40))


def test_random_rank_deficient_components_stay_sparse() -> None:
    """Random rank-deficient pair levels (_rank_deficient_stack: duplicated pair tasks with
    other gains, cycles of robots on a line, damping, goals above and below): the sparse
    component (its independent rows, the dependent ones through their coefficients) must give
    the dense path's q̇ and ranks and the numpy SVD reference's, to 1e-9 (times max(1, ‖q̇‖∞)),
    and be taken (not factored densely) in every instance."""
    sparse_used = 0
    for seed in RANK_DEFICIENT_SEEDS:
        stack, q, dependent, feats = _rank_deficient_stack(seed)
        ranks = _compare(stack, q, [0.0, 0.4])
        c = stack.build(path="structured")
        c.step(0.0, q.ravel())
        sparse_used += c.diagnostics.sparse_components > 0
        pairs = sum(1 for _, level, *_ in stack.items if level == (2 if feats["above"] else 1))
        if not feats["above"]:  # the rank the structure implies: one row less per dependency
            assert ranks["dense"][0] == pairs - dependent, (seed, feats, ranks, pairs, dependent)
    assert sparse_used == len(RANK_DEFICIENT_SEEDS), sparse_used


# case: (options of _chain, sparse components expected: the chain and the goal level stacked on
# it (2), or the goal level projected as before (1))
STACKED: dict[str, tuple[dict[str, Any], int]] = {
    "goals on every other robot": (dict(goal_every=2), 2),
    "one goal under the chain": (dict(goal_every=1000), 2),
    "goals on every third robot, duplicated pair task": (dict(goal_every=3, duplicate=True), 2),
    "goals on every other robot, ring on a line (goals' x rows dependent: projected)":
        (dict(goal_every=2, ring=True, line=True), 1),
    "goals on every other robot, ring": (dict(goal_every=2, ring=True), 2),
    "goals on every other robot, damped pairs": (dict(goal_every=2, pair_damping=0.1), 2),
    "goals on every other robot, damped goals (projected)": (dict(goal_every=2, damping=0.05), 1),
    "goals and circles on every other robot (dependent: projected)": (dict(goal_every=2, circles=True), 1),
}


@pytest.mark.parametrize("case", list(STACKED))
def test_goals_on_some_robots_stack_on_the_chain(case: str) -> None:
    """A level of single-robot rows below a chain that does not fix every robot (goals on some
    robots only) is stacked on the chain's sparse component when undamped and its rows with
    the chain's are clearly independent (the minimum-norm solution of [A; R] Δ = [0; b]),
    instead of its rows projected into a dense component: q̇ and ranks equal to the dense
    path's and the SVD reference's; the goal level's rank is its row count."""
    n = 60
    rng = np.random.default_rng(sum(map(ord, case)))
    opts, expected = STACKED[case]
    stack = _chain(n, rng, **opts)
    q = _positions(n, rng, opts.get("line", False))
    ranks = _compare(stack, q, [0.0, 0.5])
    c = stack.build(path="structured")
    c.step(0.0, q.ravel())
    assert c.diagnostics.sparse_components == expected and c.diagnostics.kkt_components == 0, case
    goals = len(range(0, n, opts["goal_every"]))
    if expected == 2:
        assert ranks["dense"][1] == 2 * goals
