"""Inequality levels: teamstack's lexicographic solve against DAQP's hierarchical mode.

    python bench/bench_inequality.py [--quick] [--batches B] [--sizes 10,30,100,300,1000] [--save] [--out PATH]
        [--steps 150] [--moving-max 30] [--passes P] [--moving-only]

Problems, built as the controller's limits and barrier rows are (docs/design.md#inequalities):

* level 1, speed limits: per robot, the 8 rows of the regular octagon inscribed in
  the disc |v| <= v_max (cos θ_s v_x + sin θ_s v_y <= v_max cos(π/8));
* level 2, barriers: per pair of robots, ė >= −γ e with e = ‖p_i − p_j‖ − d_s and
  the row (u, −u)/√2 (u: unit vector from j to i; scaled to unit norm, bound scaled
  alike) — only pairs with γ e <= 2 v_max, the others cannot bind within the speed
  limit (the row's left side is >= −√2 v_max); for the 3-robot problem also an
  obstacle barrier per robot;
* level 3, goals: q̇_i = k (g_i − p_i), 2 rows per robot.

"3 robots": a seeded configuration of 3 robots near one another and an obstacle.
"crowd N": N robots on a circle of radius R = max(1, N·0.35/π) going to the
antipodal points, snapshot at 45 % of the way (the crowded middle), with seeded
jitter. The robots of this snapshot overlap (they move on straight lines), so the
barrier level is infeasible within the speed limits: least violation, answered by the
fast path's least-violation step (docs/design.md#fast-path) or, when that gives way,
by the general lexicographic path (the "path" column says which).
"packed N": the crowded middle as a barrier-controlled crowd has it: N robots on a
jittered hexagonal grid with centre distances above d_s (no overlap), each going to
the antipodal point of the circle of radius R: the barrier rows have a common point,
so the fast path answers (docs/design.md#fast-path).

Methods, timed from Python in interleaved batches (GC off):

* teamstack prepared: `HierarchySolver.prepare(levels)` once, then per call
  `set_bounds` of the speed and barrier levels, `set_rate` of the goal level and
  `solve()` (the counterpart of DAQP's update + solve: the same data passed per call);
* teamstack warm: one `HierarchySolver` called repeatedly with the list of prebuilt
  `Level`s (`solve(levels)`: the list is converted on every call);
* teamstack plain: the function `solve_hierarchy(levels)` (its solver is kept per thread,
  so it is warm-started too);
* teamstack general: the same with `fast_path=False` (the lexicographic active set);
* teamstack cold: `solve(levels)` after `reset_warm_start()` on every call;
* DAQP Model: `daqp.Model` set up once, `update(bupper, blower)` + `solve()` per call
  (every row a soft constraint, sense 5 for equalities and 0 for inequalities,
  break_points at the level ends; its priorities are soft to ~1e-6).

Columns: median and p90 µs per call, ratios DAQP / teamstack prepared and DAQP /
teamstack plain, which path
answered (fast / general), the rows per level, the largest difference of
per-level violation ‖w_k‖ between the two. A fit of log time against log N over
the sizes >= 30 gives the exponent of each family.

Second table, a moving sequence (what a control loop solves): from "3 robots" and
"crowd N" (N <= --moving-max), the robots are moved by the answers for --steps steps of
dt = 0.033 s and the levels rebuilt at each step (the barrier rows that cannot bind are
left out, so the barrier row count changes from step to step). Every step's problem is
then solved in order, per pass:

* teamstack: new `Level`s from the step's arrays and the plain `solve_hierarchy(levels)`
  (its per-thread solver warm from the last step: docs/design.md#fast-path, "Warm start");
* DAQP: one `daqp.Model` per row-count shape, set up on that shape's first step of the
  pass, then `update(A=, bupper=, blower=)` + `solve()` (the data of the step).

Columns: the best of the passes (min over passes of µs per step, Python loop included),
the ratio, how many steps took the least-violation step, the largest |Δq̇| between the two,
the machine's 1-minute load average when the row was done.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, Dict

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, med_p90, interleaved, py_batch, save_report  # noqa: E402

VMAX, GAMMA, DS, KGOAL, SIDES = 0.5, 2.0, 0.35, 1.0, 8


def speed_rows(N):
    th = 2 * np.pi * np.arange(SIDES) / SIDES
    J = np.zeros((N * SIDES, 2 * N))
    for i in range(N):
        J[i * SIDES:(i + 1) * SIDES, 2 * i] = np.cos(th)
        J[i * SIDES:(i + 1) * SIDES, 2 * i + 1] = np.sin(th)
    return J, np.full(N * SIDES, VMAX * np.cos(np.pi / SIDES))


def barrier_rows(p, obstacles=()):
    i: Any  # a numpy index of the pairs, then a robot
    N = len(p)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    ii, jj = np.nonzero(np.triu(GAMMA * (d - DS) <= 2 * VMAX, 1))
    rows, lows = [], []
    for i, j in zip(ii, jj):
        u = (p[i] - p[j]) / d[i, j]
        r = np.zeros(2 * N)
        r[2 * i:2 * i + 2] = u / np.sqrt(2)
        r[2 * j:2 * j + 2] = -u / np.sqrt(2)
        rows.append(r)
        lows.append(-GAMMA * (d[i, j] - DS) / np.sqrt(2))
    for o in obstacles:
        for i in range(N):
            dist = np.linalg.norm(p[i] - o)
            r = np.zeros(2 * N)
            r[2 * i:2 * i + 2] = (p[i] - o) / dist
            rows.append(r)
            lows.append(-GAMMA * (dist - DS))
    return np.array(rows).reshape(-1, 2 * N), np.array(lows)


def problem_three(seed=0):
    rng = np.random.default_rng(seed)
    p = np.array([[-0.3, 0.0], [0.2, 0.25], [0.15, -0.3]]) + 0.02 * rng.normal(size=(3, 2))
    goals = np.array([[1.5, 0.2], [-1.4, -0.5], [-0.2, 1.6]])
    return p, goals, [np.array([0.3, 0.0])]


def problem_crowd(N, seed=0, frac=0.45):
    rng = np.random.default_rng(seed)
    R = max(1.0, N * 0.35 / np.pi)
    th = 2 * np.pi * np.arange(N) / N
    start = R * np.c_[np.cos(th), np.sin(th)]
    goals = -start
    p = start + frac * (goals - start) + 0.05 * R / N * rng.normal(size=(N, 2))
    return p, goals, []


def problem_packed(N, seed=0):
    rng = np.random.default_rng(seed)
    s = DS * 1.05
    k = int(np.ceil(np.sqrt(N))) + 3
    grid = np.array([[(i + 0.5 * (j % 2)) * s, j * s * np.sqrt(3) / 2] for i in range(-k, k + 1)
                     for j in range(-k, k + 1)])
    grid = grid[np.argsort(np.linalg.norm(grid, axis=1), kind="stable")[:N]]
    p = grid + 0.004 * rng.uniform(-1, 1, size=(N, 2))
    R = max(1.0, N * 0.35 / np.pi)
    ang = np.arctan2(p[:, 1], p[:, 0]) + 0.01 * rng.normal(size=N)
    goals = -R * np.c_[np.cos(ang), np.sin(ang)]
    return p, goals, []


def levels_of(p, goals, obstacles):
    N = len(p)
    Js, us = speed_rows(N)
    Jb, lb = barrier_rows(p, obstacles)
    Jg = np.eye(2 * N)
    rg = (KGOAL * (goals - p)).ravel()
    return [("speed", Js, np.full(len(us), -np.inf), us), ("barrier", Jb, lb, np.full(len(lb), np.inf)),
            ("goal", Jg, rg, rg)]


def violations(levels, x):
    out = []
    for _, J, lo, hi in levels:
        v = J @ x
        out.append(float(np.linalg.norm(np.where(v > hi, v - hi, np.where(v < lo, v - lo, 0.0)))))
    return out


def teamstack_runs(ts, levels):
    lv = [lv for lv in levels if lv[1].shape[0]]
    L = [ts.Level(J, lower=lo, upper=hi) if name != "goal" else ts.Level(J, lo) for name, J, lo, hi in lv]
    warm = ts.HierarchySolver()
    res = warm.solve(L)
    general = ts.HierarchySolver(fast_path=False)
    general.solve(L)
    cold = ts.HierarchySolver()
    prep = ts.HierarchySolver()
    prep.prepare(L)
    prep.solve()
    # the data DAQP's update takes, per level: (level number, lower, upper) or (level number, rate)
    updates = [(k + 1, None if name == "speed" else lo, hi if name == "speed" else None) if name != "goal"
               else (k + 1, lo) for k, (name, J, lo, hi) in enumerate(lv)]
    set_bounds, set_rate, solve = prep.set_bounds, prep.set_rate, prep.solve

    def prepared_call():
        for u in updates:
            if len(u) == 2:
                set_rate(u[0], u[1])
            else:
                set_bounds(u[0], u[1], u[2])
        return solve()

    def cold_call():
        cold.reset_warm_start()
        return cold.solve(L)

    return {"prepared": prepared_call, "warm": lambda: warm.solve(L), "plain": lambda: ts.solve_hierarchy(L),
            "general": lambda: general.solve(L), "cold": cold_call}, L, res


def daqp_run(levels):
    import daqp  # noqa: PLC0415
    lv = [lv for lv in levels if lv[1].shape[0]]
    A = np.ascontiguousarray(np.vstack([J for _, J, _, _ in lv]))
    lo = np.concatenate([low for _, _, low, _ in lv])
    hi = np.concatenate([h for _, _, _, h in lv])
    bl = np.ascontiguousarray(np.where(np.isinf(lo), -1e30, lo))
    bu = np.ascontiguousarray(np.where(np.isinf(hi), 1e30, hi))
    sense = np.ascontiguousarray(np.where(lo == hi, 5, 0).astype(np.intc))
    bp = np.ascontiguousarray(np.concatenate([[0], np.cumsum([J.shape[0] for _, J, _, _ in lv])]).astype(np.intc))
    n = A.shape[1]
    model = daqp.Model()
    flag, _ = model.setup(np.eye(n), np.zeros(n), A, bu, bl, sense, break_points=bp)
    if flag < 0:
        return None, None, f"setup exitflag {flag}"
    x, _, ef, info = model.solve()

    def call():
        model.update(bupper=bu, blower=bl)
        return model.solve()

    return call, np.asarray(x), f"exitflag {ef}, {info['iterations']} iterations"


def moving_sequence(ts, problem, steps, dt=0.033):
    """The levels (name, J, lower, upper) of each step of a run moved by teamstack's answers."""
    p, goals, obst = problem
    p = p.copy()
    seq = []
    for _ in range(steps):
        lv = [x for x in levels_of(p, goals, obst) if x[1].shape[0]]
        seq.append(lv)
        p = p + dt * ts.solve_hierarchy(ts_levels(ts, lv)).qdot.reshape(-1, 2)
    return seq


def ts_levels(ts, lv):
    return [ts.Level(J, lower=lo, upper=hi) if name != "goal" else ts.Level(J, lo) for name, J, lo, hi in lv]


def moving_passes(ts, seq, passes):
    """Best µs per step of each method over interleaved passes, the answers, the LV steps."""
    import daqp  # noqa: PLC0415
    import time  # noqa: PLC0415
    best = {"teamstack": np.inf, "daqp": np.inf}
    xs: list = []
    xd: list = []
    least = 0
    for _ in range(passes):
        t0 = time.perf_counter()
        xs = [ts.solve_hierarchy(ts_levels(ts, lv)).qdot for lv in seq]
        best["teamstack"] = min(best["teamstack"], (time.perf_counter() - t0) / len(seq))
        models: Dict[Any, Any] = {}
        t0 = time.perf_counter()
        xd = []
        for lv in seq:
            A = np.ascontiguousarray(np.vstack([J for _, J, _, _ in lv]))
            lo = np.concatenate([low for _, _, low, _ in lv])
            hi = np.concatenate([h for _, _, _, h in lv])
            bl = np.where(np.isinf(lo), -1e30, lo)
            bu = np.where(np.isinf(hi), 1e30, hi)
            model = models.get(A.shape)
            if model is None:
                model = models[A.shape] = daqp.Model()
                sense = np.ascontiguousarray(np.where(lo == hi, 5, 0).astype(np.intc))
                ends = np.cumsum([J.shape[0] for _, J, _, _ in lv])
                bp = np.ascontiguousarray(np.concatenate([[0], ends]).astype(np.intc))
                model.setup(np.eye(A.shape[1]), np.zeros(A.shape[1]), A, bu, bl, sense, break_points=bp)
            else:
                model.update(A=A, bupper=bu, blower=bl)
            xd.append(np.asarray(model.solve()[0]))
        best["daqp"] = min(best["daqp"], (time.perf_counter() - t0) / len(seq))
    for lv in seq:
        least += ts.HierarchySolver().solve(ts_levels(ts, lv)).least_violation
    dx = max(float(np.max(np.abs(a - b))) for a, b in zip(xs, xd))
    return best, dx, least


def moving_table(ts, args):
    sizes = [N for N in [int(v) for v in (args.sizes or "10,30").split(",")] if N <= args.moving_max]
    problems = [("3 robots", problem_three(args.seed))] + [(f"crowd {N}", problem_crowd(N, args.seed)) for N in sizes]
    passes = args.passes or (3 if args.quick else 7)
    lines = ["", f"## Moving sequence: {args.steps} steps (dt = 0.033 s), new Levels each step; "
             f"best of {passes} passes",
             "", "| problem | n | barrier rows (min-max) | row-count shapes | least-violation steps "
             "| teamstack µs/step | DAQP µs/step | DAQP / teamstack | max abs(Δq̇) | load average (1 min) |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, problem in problems:
        seq = moving_sequence(ts, problem, args.steps)
        best, dx, least = moving_passes(ts, seq, passes)
        nb = [lv[1][1].shape[0] if len(lv) == 3 else 0 for lv in seq]
        shapes = len({tuple(J.shape[0] for _, J, _, _ in lv) for lv in seq})
        lines.append(f"| {name} | {2 * len(problem[0])} | {min(nb)}-{max(nb)} | {shapes} | {least} "
                     f"| {best['teamstack'] * 1e6:.1f} | {best['daqp'] * 1e6:.1f} "
                     f"| {best['daqp'] / best['teamstack']:.2f} | {dx:.1e} | {os.getloadavg()[0]:.2f} |")
        print(lines[-1], flush=True)
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer batches, sizes up to 300")
    ap.add_argument("--batches", type=int, default=None)
    ap.add_argument("--sizes", default=None, help="crowd sizes, comma-separated (default 10,30,100,300,1000)")
    ap.add_argument("--daqp-max", type=int, default=300, help="largest crowd timed with DAQP")
    ap.add_argument("--general-max", type=int, default=100, help="largest crowd timed with the general path / cold")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=150, help="steps of the moving sequence")
    ap.add_argument("--moving-max", type=int, default=30, help="largest crowd of the moving-sequence table")
    ap.add_argument("--moving-only", action="store_true", help="only the moving-sequence table")
    ap.add_argument("--passes", type=int, default=None, help="passes of the moving sequence (default 7, --quick 3)")
    ap.add_argument("--save", action="store_true")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "inequality.md")
    args = ap.parse_args()
    sizes = [int(s) for s in (args.sizes or ("10,30,100,300" if args.quick else "10,30,100,300,1000")).split(",")]
    batches = args.batches or (7 if args.quick else 15)
    import teamstack as ts  # noqa: PLC0415
    try:
        import daqp  # noqa: F401, PLC0415
        have_daqp = True
    except Exception:  # pragma: no cover
        have_daqp = False

    lines = ["# Inequality levels: teamstack vs DAQP hierarchical", ""]
    lines += [f"- {m}" for m in machine_info()]
    lines += [f"- v_max = {VMAX} m/s ({SIDES}-gon), γ = {GAMMA} 1/s, d_s = {DS} m, goal gain {KGOAL} 1/s; "
              f"{batches} interleaved batches, median / p90 over batches of the per-call mean", ""]
    lines += ["| problem | n | rows (speed/barrier/goal) | path | prepared µs | p90 | warm µs | plain µs | general µs "
              "| cold µs | DAQP µs | p90 | DAQP / prepared | DAQP / plain | iterations (warm, cold) "
              "| max Δ‖w_k‖ vs DAQP |",
              "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
    fam_t: Dict[str, Dict[int, float]] = {"crowd": {}, "packed": {}}
    notes = []
    problems = [] if args.moving_only else [("3 robots", problem_three(args.seed))]
    for N in [] if args.moving_only else sizes:
        problems += [(f"crowd {N}", problem_crowd(N, args.seed)), (f"packed {N}", problem_packed(N, args.seed))]
    for name, (p, goals, obst) in problems:
        levels = levels_of(p, goals, obst)
        n = 2 * len(p)
        calls, L, res = teamstack_runs(ts, levels)
        t_one = py_batch(calls["prepared"], 1)
        steps = max(1, int(2e7 / max(t_one, 1.0)))  # about 20 ms per batch
        runs = {"prepared": lambda c=calls["prepared"]: py_batch(c, steps),
                "warm": lambda c=calls["warm"]: py_batch(c, steps),
                "plain": lambda c=calls["plain"]: py_batch(c, steps)}
        if len(p) <= args.general_max:
            runs["general"] = lambda c=calls["general"]: py_batch(c, max(1, steps // 4))
            runs["cold"] = lambda c=calls["cold"]: py_batch(c, max(1, steps // 4))
        dq = None
        if have_daqp and len(p) <= args.daqp_max:
            call, xd, why = daqp_run(levels)
            if call is not None:
                runs["daqp"] = lambda c=call: py_batch(c, steps)
                dq = xd
            notes.append(f"{name}: DAQP {why}")
        out = {k: med_p90(v) for k, v in interleaved(runs, batches, 1).items()}
        rw = calls["warm"]()
        rp = calls["prepared"]()
        rc = ts.HierarchySolver().solve(L)
        assert np.allclose(rp.qdot, rw.qdot, atol=1e-9) and np.allclose(rc.qdot, rw.qdot, atol=1e-9)
        it_w = sum(r.iterations for r in rw.levels)
        it_c = sum(r.iterations for r in rc.levels)
        caps = [k for k, r in enumerate(rw.levels) if r.hit_cap]
        if caps:
            notes.append(f"{name}: teamstack hit the iteration cap on levels {caps}")
        path = ("fast + least violation" if rp.least_violation else "fast") if rp.fast_path else (
            "general (fallback)" if rp.fast_path_fallback else "general")
        ours = violations(levels, rw.qdot)
        dv = ratio = ratio_plain = "n/a"
        td = ("n/a", "n/a")
        if dq is not None:
            theirs = violations(levels, dq)
            dv = f"{max(abs(a - b) for a, b in zip(ours, theirs)):.1e}"
            td = (f"{out['daqp'][0] / 1e3:.1f}", f"{out['daqp'][1] / 1e3:.1f}")
            ratio = f"{out['daqp'][0] / out['prepared'][0]:.2f}"
            ratio_plain = f"{out['daqp'][0] / out['plain'][0]:.2f}"

        def us(key):
            return f"{out[key][0] / 1e3:.1f}" if key in out else "n/a"

        rows = "/".join(str(J.shape[0]) for _, J, _, _ in levels)
        lines.append(f"| {name} | {n} | {rows} | {path} | {us('prepared')} | {out['prepared'][1] / 1e3:.1f} | "
                     f"{us('warm')} | {us('plain')} | {us('general')} | {us('cold')} | {td[0]} | {td[1]} | {ratio} "
                     f"| {ratio_plain} | {it_w}, {it_c} "
                     f"| {dv} |")
        print(lines[-1], flush=True)
        fam = name.split()[0]
        if fam in fam_t:
            fam_t[fam][len(p)] = out["prepared"][0]
        notes.append(f"{name}: slack per level (teamstack) {['%.3g' % s for s in ours]}")
    lines.append("")
    for fam, tt in fam_t.items():
        big = sorted(N for N in tt if N >= 30)
        if len(big) >= 2:
            e = np.polyfit(np.log(big), np.log([tt[N] for N in big]), 1)[0]
            lines.append(f"- fitted exponent of the prepared {fam} solve over N = {big}: {e:.2f}")
    if have_daqp:
        lines += moving_table(ts, args)
    lines += ["", "Notes:"] + [f"- {s}" for s in notes]
    report = "\n".join(lines) + "\n"
    print()
    print(report)
    if args.save:
        save_report(report, args.out)


if __name__ == "__main__":
    main()
