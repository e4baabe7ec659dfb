#!/usr/bin/env python
"""Cost of one control step of teamstack.Controller (docs/design.md#transitions, #structure).

Problem: the 3-robot Experiment-1 stack (paper Sec. V-A), highest level first:

    0. obstacle  (1 row)   robot R1, policy "always" (an equality row, as in bench_solver.py)
    1. circle    (3 rows)  one task per robot, TBG gain
    2. goal      (6 rows)  one task per robot, TBG gain

at a fixed seeded configuration, stepped at t inside the TBG windows.

Part 1: that stack with 0, 1 and 2 tasks in transition (1: goal R3 being
inserted, a = 0.5; 2: also circle R2 being removed, a = 0.5; the rows of the
full solve are the same 1/3/6 in every case). Timed two ways, in interleaved
batches:
    C++ loop        teamstack_bench.step_loop(c, t, 0, q, repeats=1, batch=B) (bench/ext: loop and timer in C++)
    Python call     c.step(t, q) per call, timed with time.perf_counter_ns

Part 2: cost versus the number of tasks in transition n_tr = 1..10, the
transitioning tasks spread over the three levels (extra obstacle / pair /
mean / variance tasks being inserted, circles and goals being removed). Each
step runs the full solve plus 2^n_tr − 1 restricted solves; the level
factorizations of common priority prefixes are shared.

Transitions are held at a fixed activation by giving the ramps a very long
duration (the activation moves by < 1e-9 over the benchmark).

Usage:  python bench/bench_controller.py [--batches B] [--batch N] [--seed S] [--save] [--out PATH]
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Dict, List, Tuple, cast
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import bench_ext, machine_info, save_report, timed  # noqa: E402

N_ROBOTS = 3
CENTER = (0.0, 0.0)
RADIUS = 1.5
D_SAFE = 0.3
T_BENCH = 5.0          # inside every TBG window [0, 20]
LONG = 1e9             # ramp duration [s] that holds an activation fixed
DT_CONTROL = 1.0 / 30  # camera rate (the paper's setting), for the Python loop's clock only


# --------------------------------------------------------------------------
# problem
# --------------------------------------------------------------------------


def configuration(seed: int):
    rng = np.random.default_rng(seed)
    angles = np.array([np.pi, 0.5 * np.pi, -0.4 * np.pi]) + rng.uniform(-0.3, 0.3, 3)
    radii = rng.uniform(2.2, 3.0, 3)
    q = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    x_o = q[0] + 0.6 * (np.array(CENTER) - q[0]) / np.linalg.norm(q[0]) + rng.uniform(-0.1, 0.1, 2)
    targets = RADIUS * np.stack([np.cos(angles + 2.0), np.sin(angles + 2.0)], axis=1)
    return q, x_o, targets


def insert_at(c, task, level, a, gain, t=T_BENCH):
    """Insert `task` so that its cosine ramp is at activation a at time t."""
    t0 = t - LONG * np.arccos(1.0 - 2.0 * a) / np.pi
    c.insert(task, level, t0, gain=gain, duration=LONG)


def remove_at(c, name, a, t=T_BENCH):
    """Remove task `name` so that its ramp down is at activation a at time t."""
    t0 = t - LONG * np.arccos(2.0 * a - 1.0) / np.pi
    c.remove(name, t0, duration=LONG)


def experiment_stack(ts, q, x_o, targets, with_goal3=True):
    T, G = ts.tasks, ts.gains
    c = ts.Controller(N_ROBOTS, transition_cap=12)
    for _ in range(3):
        c.add_level()
    c.add_task(T.Obstacle(0, x_o, D_SAFE, name="obstacle_R1"), 1, gain=G.Constant(1.0))
    for i in range(N_ROBOTS):
        c.add_task(T.Circle(i, CENTER, RADIUS, name=f"circle_R{i + 1}"), 2, gain=G.TBG(0.0, 20.0))
    for i in range(N_ROBOTS if with_goal3 else N_ROBOTS - 1):
        c.add_task(T.Goal(i, targets[i], name=f"goal_R{i + 1}"), 3, gain=G.TBG(0.0, 20.0))
    return c


def case_controller(ts, n_tr, q, x_o, targets):
    """The Experiment-1 stack with 0, 1 or 2 tasks in transition."""
    c = experiment_stack(ts, q, x_o, targets, with_goal3=(n_tr == 0))
    if n_tr >= 1:
        insert_at(c, ts.tasks.Goal(2, targets[2], name="goal_R3"), 3, 0.5, ts.gains.TBG(0.0, 20.0))
    if n_tr >= 2:
        remove_at(c, "circle_R2", 0.5)
    return c


def scaling_controller(ts, n_tr, q, x_o, targets):
    """n_tr tasks in transition spread over the three levels."""
    T, G = ts.tasks, ts.gains
    c = experiment_stack(ts, q, x_o, targets)
    rng = np.random.default_rng(1000 + n_tr)
    edits: List[Tuple[str, Any, Any]] = [  # (kind, level or name, task factory)
        ("remove", "goal_R3", None),
        ("remove", "circle_R2", None),
        ("insert", 1, lambda: T.PairAvoidance(0, 1, 0.4, name="pair_R1R2")),
        ("remove", "goal_R2", None),
        ("insert", 3, lambda: T.Mean((0.1, 0.0), name="mean")),
        ("remove", "circle_R3", None),
        ("insert", 1, lambda: T.Obstacle(1, x_o + (0.8, 0.3), D_SAFE, name="obstacle_R2")),
        ("remove", "goal_R1", None),
        ("insert", 2, lambda: T.Variance((1.0, 1.0), name="variance")),
        ("insert", 1, lambda: T.PairAvoidance(1, 2, 0.4, name="pair_R2R3")),
    ]
    for kind, where, make in edits[:n_tr]:
        a = float(rng.uniform(0.2, 0.8))
        if kind == "remove":
            remove_at(c, where, a)
        else:
            insert_at(c, make(), where, a, G.Constant(float(rng.uniform(0.5, 1.5))))
    return c


# --------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------


def cpp_batch(c, q, batch, t=T_BENCH):
    """One C++-timed batch of `batch` steps at time t; ns per step (teamstack_bench, bench/ext)."""
    ext, why = bench_ext()
    if ext is None:
        raise SystemExit(why)
    out = ext.step_loop(c, t, 0.0, np.ascontiguousarray(q, dtype=float), repeats=1, batch=batch)
    return float(np.mean(out))


def python_batch(c, q, batch):
    step = c.step
    t = T_BENCH
    t0 = time.perf_counter_ns()
    for _ in range(batch):
        step(t, q)
    t1 = time.perf_counter_ns()
    return (t1 - t0) / batch


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, default=50, help="timed batches per row (default 50)")
    ap.add_argument("--batch", type=int, default=1000, help="steps per batch for n_tr <= 2 (default 1000)")
    ap.add_argument("--warmup", type=int, default=3, help="untimed warm-up batches (default 3)")
    ap.add_argument("--max-ntr", type=int, default=10, help="largest n_tr of the scaling table (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="configuration seed (default 0)")
    ap.add_argument("--save", action="store_true", help="also write the report to bench/results/controller.md")
    ap.add_argument("--out", type=Path, default=None, help="with --save: write here instead")
    args = ap.parse_args(argv)

    try:
        import teamstack as ts
    except Exception as exc:  # ImportError or a broken extension
        print(f"import teamstack failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1

    q, x_o, targets = configuration(args.seed)
    lines = ["# Controller step benchmark", ""]
    lines += [f"- {s}" for s in machine_info()]
    lines.append(f"- teamstack from {ts.__file__}")
    lines.append(f"- problem: 3 robots (n = 6), levels obstacle R1 (1 row) > circle (3 rows) > goal (6 rows), "
                 f"TBG gains (t0 = 0, tf = 20 s, δ = 0.01) on circles and goals, stepped at t = {T_BENCH} s, "
                 f"seed {args.seed}")
    lines.append(f"- timing: {args.batches} interleaved batches (+{args.warmup} warm-up), GC off; "
                 "median / p90 over batches of the per-step mean")
    lines.append("")

    # ---------------------------------------------------------------- part 1
    cases = {}
    for n_tr in (0, 1, 2):
        c = case_controller(ts, n_tr, q, x_o, targets)
        qdot = np.asarray(c.step(T_BENCH, q))
        d = c.diagnostics
        assert d.n_transition == n_tr, (n_tr, d.n_transition)
        cases[n_tr] = (c, d, qdot)
    # sanity: with no transition the step is the plain hierarchy
    c0, d0, qd0 = cases[0]
    levels: Dict[int, List[Tuple[np.ndarray, np.ndarray]]] = {}
    check = "n/a"
    try:
        T, G = ts.tasks, ts.gains
        tasks = ([(T.Obstacle(0, x_o, D_SAFE), 0, G.Constant(1.0))]
                 + [(T.Circle(i, CENTER, RADIUS), 1, G.TBG(0.0, 20.0)) for i in range(N_ROBOTS)]
                 + [(T.Goal(i, targets[i]), 2, G.TBG(0.0, 20.0)) for i in range(N_ROBOTS)])
        for task, lv, g in tasks:
            J = np.asarray(task.jacobian(q, T_BENCH))
            r = -cast(float, g.alpha(T_BENCH)) * np.asarray(task.value(q, T_BENCH))
            levels.setdefault(lv, []).append((J, r))
        lvl = [ts.Level(np.vstack([j for j, _ in levels[k]]), np.concatenate([r for _, r in levels[k]]))
               for k in sorted(levels)]
        ref = ts.solve_hierarchy(lvl).qdot
        check = f"{np.max(np.abs(qd0.ravel() - ref)):.1e}"
    except Exception as exc:  # pragma: no cover - report only
        check = f"failed: {exc}"

    runs = {}
    for n_tr, (c, _, _) in cases.items():
        runs[(n_tr, "C++ loop")] = (lambda c=c: cpp_batch(c, q, args.batch))
        runs[(n_tr, "Python call")] = (lambda c=c: python_batch(c, q, args.batch))
    res = timed(runs, args.batches, args.warmup)

    lines.append("## Experiment-1 stack, 0-2 tasks in transition")
    lines.append("")
    lines.append(f"{args.batch} steps per batch. Target: ≤ 2 µs median in C++ for 0-2 transitions "
                 f"(the paper's figure: < 1 ms per iteration).")
    lines.append("")
    lines.append("| n_tr | in transition | restricted solves | solves | factorizations | "
                 "C++ median ns | C++ p90 ns | Python median ns | Python p90 ns |")
    lines.append("|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    what = {0: "—", 1: "goal R3 inserted (a = 0.5)", 2: "goal R3 inserted, circle R2 removed (a = 0.5)"}
    worst = 0.0
    for n_tr, (_c, d, _) in cases.items():
        cm, cp = res[(n_tr, "C++ loop")]
        pm, pp = res[(n_tr, "Python call")]
        worst = max(worst, cm)
        lines.append(f"| {n_tr} | {what[n_tr]} | {d.restricted_solves} | {d.solve_count} | {d.factorizations} | "
                     f"{cm:.0f} | {cp:.0f} | {pm:.0f} | {pp:.0f} |")
    lines.append("")
    lines.append(f"- target ≤ 2000 ns median (C++, n_tr ≤ 2): {'met' if worst <= 2000 else 'NOT met'} "
                 f"(worst median {worst:.0f} ns)")
    lines.append(f"- n_tr = 0: max |Δq̇| against teamstack.solve_hierarchy on the same levels: {check}")
    lines.append("- Python call = the C++ step + nanobind argument conversion and the (N, 2) result array")
    lines.append("")

    # ---------------------------------------------------------------- part 2
    lines.append("## Cost versus tasks in transition (C++ loop)")
    lines.append("")
    lines.append("Tasks in transition spread over the three levels (in order: goal R3 −, circle R2 −, "
                 "pair R1–R2 + (level 1), goal R2 −, mean + (level 3), circle R3 −, obstacle R2 + (level 1), "
                 "goal R1 −, variance + (level 2), pair R2–R3 + (level 1); − removed, + inserted). "
                 "Steps per batch: max(5, batch / 2^max(0, n_tr − 2)).")
    lines.append("")
    lines.append("| n_tr | restricted solves | solves | factorizations | factorizations / solve | "
                 "median µs | p90 µs | median ns per solve |")
    lines.append("|---:|---:|---:|---:|---:|---:|---:|---:|")
    scaling_batches = max(5, args.batches // 2)
    for n_tr in range(1, args.max_ntr + 1):
        c = scaling_controller(ts, n_tr, q, x_o, targets)
        c.step(T_BENCH, q)
        d = c.diagnostics
        assert d.n_transition == n_tr, (n_tr, d.n_transition)
        batch = max(5, int(args.batch / 2 ** max(0, n_tr - 2)))
        med, p90 = timed({"cpp": lambda c=c, b=batch: cpp_batch(c, q, b)}, scaling_batches, 1)["cpp"]
        lines.append(f"| {n_tr} | {d.restricted_solves} | {d.solve_count} | {d.factorizations} | "
                     f"{d.factorizations / d.solve_count:.2f} | {med / 1e3:.2f} | {p90 / 1e3:.2f} | "
                     f"{med / d.solve_count:.0f} |")
    lines.append("")
    lines.append(f"- {scaling_batches} batches per row (+1 warm-up).")
    lines.append("- solves = 2^n_tr (the full solve plus the restricted ones); a level is factored once per "
                 "distinct set of transitioning tasks on it and above, so factorizations grow more slowly "
                 "than p · 2^n_tr.")

    report = "\n".join(lines) + "\n"
    print(report, end="")
    if args.save:
        save_report(report, args.out or HERE / "results" / "controller.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
