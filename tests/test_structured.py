"""The structured solver path equals the dense reference path (docs/design.md#hierarchy, #transitions, #structure).

``Controller(path="structured")`` keeps the row space of the levels above as
orthonormal blocks on the supports of the rows (local tasks stay local, global
tasks are a few dense rows); ``path="dense"`` carries a null-space basis over
every column of a group; ``split_groups=False`` + dense solves the whole team as
one hierarchy (no grouping at all). All three must give the same q̇ and the same
per-level rank, including with

- random team sizes (2..30) and 1-5 levels in random order (local tasks below
  global ones and the other way round), undamped or damped (1e-3..1e-1);
- rank-deficient levels: two goals for one robot on one level, a mean together
  with the goals of all its robots, a variance whose robots share an x
  coordinate, a local task under a goal of the same robot (no freedom left);
- several independent groups (tasks coupling only some robots), robots with
  no task at all;
- tasks in transition: inserted and removed with cosine / quintic ramps, and a
  window-policy task, stepped mid-ramp.

Each instance is built three times from the same seed (fresh task objects), and
the three controllers are stepped at the same times and positions. q̇ must agree
to 1e-9 (times max(1, ‖q̇‖∞), because damped near-singular levels give large
velocities). Steps without any task in transition are also checked against the
strict hierarchy of eqs. 7-9 written here with a numpy SVD null-space basis,
which is written differently from both paths.

``diagnostics.groups`` is checked against the connected components of the
robots coupled by the active tasks, computed here with a union-find.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from conftest import hierarchy_ref  # the shared numpy reference of the strict hierarchy
import teamstack as ts
from teamstack import tasks as T
from teamstack.gains import Constant

TOL = 1e-9
N_INSTANCES = 120
T_EDIT = 1.0  # stack edits (insert / remove) at this time [s]
# Rank rule of the reference: singular values below max(1e-12, 1e-10 × the largest) are
# zero. (The controller's rule is per row, relative to each row's norm; they agree on these
# instances, whose rows are either exactly dependent or well away from dependent.)
SV_ABS, SV_REL = 1e-12, 1e-10


# ---------------------------------------------------------------------------
# random instances
# ---------------------------------------------------------------------------


class Spec:
    """One task of an instance: a factory (fresh task object per controller), its level and gain.

    ``level`` is the index into the instance's levels (0 = highest); the controller
    numbers the same level ``level + 1``."""

    def __init__(self, kind, make, level, alpha, robots, **opts):
        self.kind = kind
        self.make = make
        self.level = level
        self.alpha = alpha
        self.robots = robots  # None = every robot of the team
        self.opts = opts      # add_task keywords (policy, start, end, duration, shape)
        self.name = None


class Instance:
    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.seed = seed
        self.rng = rng
        N = self.N = int(rng.integers(2, 31))
        self.q = rng.uniform(-3.0, 3.0, size=(N, 2))
        # independent clusters of robots: coupling tasks stay inside one cluster
        n_clusters = int(rng.integers(1, min(N, 6) + 1))
        perm = rng.permutation(N)
        cuts: Any = np.sort(rng.choice(np.arange(1, N), size=n_clusters - 1, replace=False)) if n_clusters > 1 else []
        self.clusters = [sorted(int(r) for r in c) for c in np.split(perm, cuts)]
        self.p = int(rng.integers(1, 6))
        self.damping = [0.0 if rng.random() < 0.5 else float(10 ** rng.uniform(-3, -1)) for _ in range(self.p)]
        self.specs = []
        self.features = set()
        self._counter = 0
        n_tasks = int(rng.integers(1, max(2, 2 * N) + 1))
        for _ in range(n_tasks):
            self.specs.append(self.random_spec())
        self.rank_deficiency()
        # a window-policy task (ramps in mid-run) now and then
        if rng.random() < 0.3:
            sp = self.random_spec()
            d = float(rng.uniform(0.5, 2.0))
            sp.opts = dict(policy="window", start=T_EDIT + 0.2, end=1e6, duration=d,
                           shape=str(rng.choice(["cosine", "quintic"])))
            self.specs.append(sp)
            self.features.add("window")
        for sp in self.specs:
            self.name(sp)
        # edits at T_EDIT: inserted tasks and removed ones (1..5 transitions in all)
        n_edit = int(rng.integers(0, 6))
        self.edits = []
        removable = [sp for sp in self.specs if "policy" not in sp.opts]
        for _ in range(n_edit):
            d = float(rng.uniform(0.5, 2.0))
            shape = str(rng.choice(["cosine", "quintic"]))
            if removable and rng.random() < 0.4:
                sp = removable.pop(int(rng.integers(len(removable))))
                dur = 0.0 if rng.random() < 0.15 else d  # sometimes abrupt
                self.edits.append(("remove", sp, dur, shape))
            else:
                sp = self.random_spec()
                self.name(sp)
                self.edits.append(("insert", sp, d, shape))
        if self.edits:
            self.features.add("transitions")
        if len(self.clusters) > 1:
            self.features.add("groups")
        # step times: before the edits, then mid-ramp and after
        self.times = [0.0, T_EDIT] + sorted(float(x) for x in T_EDIT + rng.uniform(0.05, 2.5, size=3))

    # -- task factories ----------------------------------------------------
    def name(self, sp):
        sp.name = f"{sp.kind}{self._counter}"
        self._counter += 1

    def level(self):
        return int(self.rng.integers(self.p))

    def alpha(self):
        return float(self.rng.uniform(0.3, 2.0))

    def local_spec(self, kind=None, robot=None, level=None):
        rng, q = self.rng, self.q
        kind = kind or str(rng.choice(["circle", "goal", "obstacle", "pair"]))
        i = int(rng.integers(self.N)) if robot is None else robot
        level = self.level() if level is None else level
        if kind == "pair":
            cl = next(c for c in self.clusters if i in c)
            if len(cl) < 2:
                kind = "goal"
            else:
                j = int(rng.choice([r for r in cl if r != i]))
                ds = float(rng.uniform(0.1, 0.5))
                return Spec("pair", lambda n, i=i, j=j, ds=ds: T.PairAvoidance(i, j, ds, name=n),
                            level, self.alpha(), [i, j])
        if kind == "circle":
            c = tuple(rng.uniform(-2, 2, 2))
            r = float(rng.uniform(0.5, 2.0))
            return Spec("circle", lambda n, i=i, c=c, r=r: T.Circle(i, c, r, name=n), level, self.alpha(), [i])
        if kind == "goal":
            g = tuple(rng.uniform(-3, 3, 2))
            return Spec("goal", lambda n, i=i, g=g: T.Goal(i, g, name=n), level, self.alpha(), [i])
        # obstacle at a non-degenerate distance from the robot
        phi = rng.uniform(0, 2 * np.pi)
        xo = tuple(q[i] + rng.uniform(0.3, 1.5) * np.array([np.cos(phi), np.sin(phi)]))
        ds = float(rng.uniform(0.1, 0.4))
        return Spec("obstacle", lambda n, i=i, xo=xo, ds=ds: T.Obstacle(i, xo, ds, name=n),
                    level, self.alpha(), [i])

    def global_robots(self, min_size):
        """All robots (None), a whole cluster, or a random subset of one cluster."""
        rng = self.rng
        if rng.random() < 0.15 and self.N >= min_size:
            return None
        big = [c for c in self.clusters if len(c) >= min_size]
        if not big:
            return None if self.N >= min_size else None
        cl = big[int(rng.integers(len(big)))]
        k = int(rng.integers(min_size, len(cl) + 1))
        return sorted(int(r) for r in rng.choice(cl, size=k, replace=False))

    def global_spec(self, kind=None, robots="random", level=None):
        rng = self.rng
        x: Any
        kind = kind or str(rng.choice(["mean", "variance", "adjacent"]))
        level = self.level() if level is None else level
        min_size = 1 if kind == "mean" else 2
        if robots == "random":
            robots = self.global_robots(min_size)
        if kind == "mean":
            x = tuple(rng.uniform(-1, 1, 2))
            return Spec("mean", lambda n, x=x, rs=robots: T.Mean(x, robots=rs, name=n), level, self.alpha(), robots)
        if kind == "variance":
            x = tuple(rng.uniform(0.2, 2.0, 2))
            return Spec("variance", lambda n, x=x, rs=robots: T.Variance(x, robots=rs, name=n),
                        level, self.alpha(), robots)
        x = float(rng.uniform(0.5, 5.0))
        return Spec("adjacent", lambda n, x=x, rs=robots: T.AdjacentDistance(x, robots=rs, name=n),
                    level, self.alpha(), robots)

    def random_spec(self):
        return self.local_spec() if self.rng.random() < 0.7 else self.global_spec()

    def rank_deficiency(self):
        """Add exactly dependent rows (each with some probability)."""
        rng = self.rng
        if rng.random() < 0.3:  # two goals for one robot on one level
            i, lv = int(rng.integers(self.N)), self.level()
            self.specs += [self.local_spec("goal", i, lv), self.local_spec("goal", i, lv)]
            self.features.add("two goals")
        if rng.random() < 0.25:  # variance over robots sharing an x coordinate
            cl = max(self.clusters, key=len)
            if len(cl) >= 2:
                rs = sorted(int(r) for r in rng.choice(cl, size=int(rng.integers(2, len(cl) + 1)), replace=False))
                self.q[rs, 0] = self.q[rs[0], 0]
                self.specs.append(self.global_spec("variance", rs))
                self.features.add("shared x")
        if rng.random() < 0.2:  # a mean with the goals of all its robots on the same level
            cl = self.clusters[int(rng.integers(len(self.clusters)))]
            lv = self.level()
            self.specs.append(self.global_spec("mean", list(cl), lv))
            self.specs += [self.local_spec("goal", r, lv) for r in cl]
            self.features.add("mean+goals")
        if rng.random() < 0.25 and self.p >= 2:  # a local task below a goal of the same robot
            i = int(rng.integers(self.N))
            self.specs.append(self.local_spec("goal", i, 0))
            self.specs.append(self.local_spec(str(rng.choice(["circle", "obstacle"])), i, self.p - 1))
            self.features.add("no freedom left")

    # -- controllers -------------------------------------------------------
    def build(self, **options):
        c = ts.Controller(self.N, transition_cap=12, **options)
        for lam in self.damping:
            c.add_level(damping=lam)
        for sp in self.specs:
            c.add_task(sp.make(sp.name), sp.level + 1, gain=Constant(sp.alpha), **sp.opts)
        return c

    def apply_edits(self, c):
        for kind, sp, dur, shape in self.edits:
            if kind == "insert":
                c.insert(sp.make(sp.name), sp.level + 1, T_EDIT, gain=Constant(sp.alpha), duration=dur, shape=shape)
            else:
                c.remove(sp.name, T_EDIT, duration=dur, shape=shape)


def reference_levels(inst, c, q, t):
    """The active stack of controller c (no task in transition) as numpy levels."""
    active = {s.name for s in c.status() if s.activation > 0.0}
    specs = {sp.name: sp for sp in inst.specs}
    specs.update({sp.name: sp for _, sp, _, _ in inst.edits})
    by_level: dict[int, list[Any]] = {}
    for name in active:
        sp = specs[name]
        task = sp.make(name)
        J = np.asarray(task.jacobian(q, t))
        rate = -sp.alpha * np.asarray(task.value(q, t))
        by_level.setdefault(sp.level, []).append((J, rate))
    return [(np.vstack([j for j, _ in by_level[k]]), np.concatenate([r for _, r in by_level[k]]),
             inst.damping[k]) for k in sorted(by_level)]


def components(c, inst):
    """Connected components (robot sets) of the robots coupled by the active tasks."""
    parent = list(range(inst.N))

    def root(r):
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    specs = {sp.name: sp for sp in inst.specs}
    specs.update({sp.name: sp for _, sp, _, _ in inst.edits})
    touched: set[Any] = set()
    for s in c.status():
        if not s.activation > 0.0:
            continue
        rs = specs[s.name].robots
        rs = list(range(inst.N)) if rs is None else rs
        touched.update(rs)
        for r in rs[1:]:
            parent[root(r)] = root(rs[0])
    comps: dict[Any, Any] = {}
    for r in touched:
        comps.setdefault(root(r), set()).add(r)
    return list(comps.values())


# ---------------------------------------------------------------------------
# the equivalence
# ---------------------------------------------------------------------------

SEEDS = list(range(N_INSTANCES))


@pytest.mark.parametrize("seed", SEEDS)
def test_structured_equals_dense(seed):
    inst = Instance(seed)
    ctrls = {
        "structured": inst.build(path="structured"),
        "dense": inst.build(path="dense"),
        "one hierarchy": inst.build(path="dense", split_groups=False),
        "auto": inst.build(),
    }
    q = inst.q
    for t in inst.times:
        if t == T_EDIT:
            for c in ctrls.values():
                inst.apply_edits(c)
        out = {k: np.asarray(c.step(t, q)).ravel() for k, c in ctrls.items()}
        diag = {k: c.diagnostics for k, c in ctrls.items()}
        ref = out["dense"]
        scale = max(1.0, float(np.max(np.abs(ref))))
        ctx = f"seed {seed}, N {inst.N}, levels {inst.p}, t {t:.3f}, features {sorted(inst.features)}"
        for k in ("structured", "one hierarchy", "auto"):
            err = float(np.max(np.abs(out[k] - ref)))
            assert err <= TOL * scale, f"{k} vs dense: max |Δq̇| = {err:.3g} (scale {scale:.3g}); {ctx}"
            ranks = [lv.rank for lv in diag[k].levels]
            assert ranks == [lv.rank for lv in diag["dense"].levels], (k, ranks, ctx)
            assert [lv.rows for lv in diag[k].levels] == [lv.rows for lv in diag["dense"].levels], ctx
            np.testing.assert_allclose([lv.residual for lv in diag[k].levels],
                                       [lv.residual for lv in diag["dense"].levels],
                                       rtol=0, atol=1e-8 * scale, err_msg=ctx)
        # grouping: structured and dense split the same way; one hierarchy is one group
        d_s, d_d, d_1 = diag["structured"], diag["dense"], diag["one hierarchy"]
        assert (d_s.groups, d_s.n_transition, d_s.restricted_solves) == \
               (d_d.groups, d_d.n_transition, d_d.restricted_solves), ctx
        assert d_1.n_transition == d_d.n_transition
        assert d_1.groups == (1 if d_d.groups else 0)
        assert d_1.restricted_solves == (2 ** d_1.n_transition - 1 if d_1.groups else 0)
        # an independent reference when nothing is in transition
        if d_d.n_transition == 0:
            levels = reference_levels(inst, ctrls["dense"], q, t)
            if levels:
                qref = hierarchy_ref(levels, 2 * inst.N)
                err = float(np.max(np.abs(ref - qref)))
                assert err <= 1e-8 * max(1.0, float(np.max(np.abs(qref)))), \
                    f"dense vs SVD reference: {err:.3g}; {ctx}"


def test_instances_cover_the_brief():
    """The random instances include every feature the equivalence must hold for."""
    seen = set()
    sizes, levels, groups, damped, transitions = set(), set(), set(), 0, 0
    locals_below_globals = 0
    for seed in SEEDS:
        inst = Instance(seed)
        seen |= inst.features
        sizes.add(inst.N)
        levels.add(inst.p)
        groups.add(len(inst.clusters))
        damped += any(lam > 0 for lam in inst.damping)
        transitions += bool(inst.edits)
        glob = [sp.level for sp in inst.specs if sp.kind in ("mean", "variance", "adjacent")]
        loc = [sp.level for sp in inst.specs if sp.kind not in ("mean", "variance", "adjacent")]
        locals_below_globals += bool(glob and loc and max(loc) > min(glob))
    assert {"two goals", "shared x", "mean+goals", "no freedom left", "groups", "transitions", "window"} <= seen
    assert min(sizes) == 2 and max(sizes) >= 28
    assert levels == {1, 2, 3, 4, 5}
    assert damped >= 30 and transitions >= 50 and locals_below_globals >= 30
    assert max(groups) >= 5


@pytest.mark.parametrize("seed", SEEDS[:40])
def test_groups_are_connected_components(seed):
    inst = Instance(seed)
    c = inst.build()
    for t in inst.times:
        if t == T_EDIT:
            inst.apply_edits(c)
        c.step(t, inst.q)
        comps = components(c, inst)
        assert c.diagnostics.groups == len(comps), (seed, t, comps)


def test_groups_hand_made():
    """10 robots: pairs (0,1), (1,2) chain; a variance over {3, 4, 5}; goals on 6 and 7; 8, 9 idle."""
    c = ts.Controller(10)
    c.add_level()
    c.add_level()
    c.add_task(T.PairAvoidance(0, 1, 0.2), 1)
    c.add_task(T.PairAvoidance(1, 2, 0.2), 1)
    c.add_task(T.Variance((1, 1), robots=[3, 4, 5]), 2)
    c.add_task(T.Goal(6, (0, 0)), 2)
    c.add_task(T.Goal(7, (0, 0)), 2)
    c.add_task(T.Circle(3, (0, 0), 1.0), 1)
    q = np.random.default_rng(0).uniform(-2, 2, (10, 2))
    qd = c.step(0.0, q)
    assert c.diagnostics.groups == 4  # {0,1,2}, {3,4,5}, {6}, {7}
    assert np.all(qd[8:] == 0.0)
    # a mean over {2, 3} joins the first two groups once it is active (even mid-ramp)
    c.insert(T.Mean((0, 0), robots=[2, 3], name="m"), 2, 1.0, duration=1.0)
    c.step(1.0, q)
    assert c.diagnostics.groups == 4  # a = 0 at the insertion time: not active yet
    c.step(1.5, q)
    assert c.diagnostics.groups == 3
    assert c.diagnostics.n_transition == 1 and c.diagnostics.restricted_solves == 1
    c.step(3.0, q)
    assert c.diagnostics.groups == 3 and c.diagnostics.restricted_solves == 0


# ---------------------------------------------------------------------------
# rank decisions must not depend on the grouping or the path
# ---------------------------------------------------------------------------


def _tiny_pivot_stack(path, split_groups=True, couple=True, eps=5e-11):
    """Level 0: a goal on robot 0 (rows of norm 1) and a circle on robot 1, which sits eps
    from the circle's centre (a Jacobian row of norm eps: above the absolute tolerance,
    1e-12, but below rank_tolerance (1e-10) × the largest pivot of the level). Level 1: a
    pair avoidance that couples robots 0 and 1 into one group (couple=True), so that the
    level-0 rows are in one hierarchy but in two components of support."""
    c = ts.Controller(2, path=path, split_groups=split_groups)
    c.add_level()
    c.add_level()
    c.add_task(T.Goal(0, (1.0, 1.0), name="g0"), 1)
    c.add_task(T.Circle(1, (0.0, 0.0), 1.0, name="c1"), 1)
    if couple:
        c.add_task(T.PairAvoidance(0, 1, 0.2, name="pair"), 2)
    q = np.array([[3.0, 2.0], [eps, 0.0]])
    qd = np.asarray(c.step(0.0, q)).ravel()
    return qd, [lv.rank for lv in c.diagnostics.levels]


@pytest.mark.parametrize("couple", [True, False], ids=["one group", "two groups"])
def test_rank_decision_does_not_depend_on_the_path(couple):
    """A level with rows of very different scale: the rank (and so q̇) must not depend on
    whether the level is factored as one matrix (dense, one hierarchy), per group (dense,
    split) or per component of support (structured).

    Regression: with the former rule (a pivot below rank_tolerance × the largest pivot of
    the level counts as zero) one dense hierarchy gave rank 2 and q̇ ≈ 1 m/s for robot 1,
    while the split and structured paths gave rank 3 and q̇ ≈ 1e10 m/s. The rule is now per
    row (relative to the row's own norm, SolverOptions), the same in every path."""
    qd_1, rank_1 = _tiny_pivot_stack("dense", split_groups=False, couple=couple)
    out = {"dense": _tiny_pivot_stack("dense", couple=couple),
           "structured": _tiny_pivot_stack("structured", couple=couple)}
    for k, (qd, rank) in out.items():
        assert rank == rank_1, f"{k}: ranks per level {rank}, one dense hierarchy {rank_1}"
        assert np.max(np.abs(qd - qd_1)) <= TOL * max(1.0, np.max(np.abs(qd_1))), (k, qd, qd_1)
