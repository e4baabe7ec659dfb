#!/usr/bin/env python
"""Scaling of teamstack.Controller.step with the team size (docs/design.md#structure).

Four parts, every comparison measured in this one process (memory: one
subprocess per configuration), peers in interleaved batches (rotating order,
GC off), so that machine noise hits them alike:

(a) Experiment 1 (3 robots, obstacle > circle > goal, the stack of
    bench_controller.py): one controller step timed in the C++ loop
    (teamstack_bench.step_loop, bench/ext) and from Python (c.step), and the wall time of the
    whole closed-loop run teamstack.simulate("exp1") (50 s, 1 ms RK4
    integration, 30 Hz control), median of several runs. Target ≤ 0.1 s.

(b) N = 10 ... 10000 robots, two stacks (highest level first):
      Exp-2-like   obstacle per robot (always active, obstacles 0.5-1 m away
                   in random directions, so the rows are non-degenerate) >
                   variance > adjacent distance > mean (all robots, one group)
      local        circle per robot > goal per robot (N independent robots)
    Constant gains, undamped levels (so every peer solves the same problem;
    DAQP has no damping). Methods: the default controller (path "auto",
    split_groups on), path="dense", split_groups=False, split_groups=False with
    path="dense" (one dense hierarchy over all 2N columns), the plain numpy
    transcription of eqs. 8-9 (bench/_numpy_reference.py) on the levels built
    with the tasks' .jacobian/.value, and DAQP's hierarchical mode
    (daqp.Model, update + solve per call, as in bench_solver.py). A method runs
    at a size only while one call is predicted (cubically from the previous
    size) and measured to take less than its limit. The exponent of step time
    vs N is a least-squares fit on log-log over N ≥ 100.

(c) n_tr = 1 ... 10 goals being inserted (mid-ramp) in a 10-robot team with a
    circle per robot: all on one robot (one coupled set), on different robots
    coupled by a mean over the team, and on different independent robots.

(d) Peak memory: per configuration, a subprocess resets VmHWM
    (/proc/self/clear_refs), builds the controller and steps it, and reports
    VmRSS / VmHWM growth (/proc/self/status), ru_maxrss and the Python-side
    allocations (tracemalloc; its own bookkeeping is subtracted from the RSS
    growth). Bytes per robot at N = 1000 vs 10000 tell whether memory is O(N).

Usage:  python bench/bench_scale.py [--quick] [--save] [--plot PATH] [--out REPORT.md] [--seed S]
        --save writes the plot bench/results/scaling.png (--plot: elsewhere); the report
        goes to stdout (and to --out if given).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Tuple

# Single-threaded BLAS for the numpy / DAQP peers, as the teamstack core is single-threaded;
# on a loaded 2-CPU machine multi-threaded OpenBLAS was 4-15x slower and erratic for these
# sizes. Set OPENBLAS_NUM_THREADS / OMP_NUM_THREADS yourself to override.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import interleaved, machine_info, med, p90, py_batch  # noqa: E402
from _numpy_reference import solve_hierarchy_numpy  # noqa: E402
from bench_controller import T_BENCH, configuration, cpp_batch, experiment_stack, insert_at  # noqa: E402

TARGET_1000 = 1e6     # ns, Exp-2-like N = 1000
TARGET_10000 = 1e7    # ns, Exp-2-like N = 10000
TARGET_EXPONENT = 1.2
TARGET_SIM = 0.1      # s, simulate("exp1")


# --------------------------------------------------------------------------
# timing helpers
# --------------------------------------------------------------------------


def fmt_ns(ns):
    if ns is None or not np.isfinite(ns):
        return "—"
    if ns < 1e4:
        return f"{ns / 1e3:.2f} µs"
    if ns < 1e7:
        return f"{ns / 1e6:.3f} ms"
    return f"{ns / 1e9:.3f} s"


def fit_exponent(ns, ts_, nmin=100):
    pts = [(n, t) for n, t in zip(ns, ts_) if n >= nmin and t is not None and np.isfinite(t)]
    if len(pts) < 2:
        return None
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


# --------------------------------------------------------------------------
# problems
# --------------------------------------------------------------------------


def team_positions(N, seed):
    """N robots spread uniformly at a constant density (square of side 2√N m)."""
    rng = np.random.default_rng(seed)
    side = math.sqrt(N)
    return rng.uniform(-side, side, size=(N, 2)), rng


def exp2_tasks(ts, N, seed):
    """[(task, level)] of the Exp-2-like stack and the positions."""
    T = ts.tasks
    q, rng = team_positions(N, seed)
    out = []
    for i in range(N):
        phi = rng.uniform(0.0, 2.0 * math.pi)
        xo = q[i] + rng.uniform(0.5, 1.0) * np.array([math.cos(phi), math.sin(phi)])
        out.append((T.Obstacle(i, (float(xo[0]), float(xo[1])), 0.2, name=f"obstacle{i}"), 1))
    R = 0.5 * math.sqrt(N)
    out.append((T.Variance(tuple(T.regular_polygon_variance(R)), name="variance"), 2))
    out.append((T.AdjacentDistance(float(T.regular_polygon_adjacent_distance(N, R)) if N >= 2 else 1.0,
                                   name="adjacent"), 3))
    out.append((T.Mean((0.5, 0.25), name="mean"), 4))
    return out, q, 4


def local_tasks(ts, N, seed):
    T = ts.tasks
    q, rng = team_positions(N, seed)
    side = math.sqrt(N)
    out = []
    for i in range(N):
        c = q[i] + rng.uniform(-1.0, 1.0, 2)
        out.append((T.Circle(i, (float(c[0]), float(c[1])), 1.0, name=f"circle{i}"), 1))
    for i in range(N):
        g = rng.uniform(-side, side, 2)
        out.append((T.Goal(i, (float(g[0]), float(g[1])), name=f"goal{i}"), 2))
    return out, q, 2


STACKS = {"exp2": ("Exp-2-like: obstacle/robot > variance > adjacent distance > mean", exp2_tasks),
          "local": ("local: circle/robot > goal/robot", local_tasks)}


def build(ts, stack, N, seed, **options):
    """Controller for a stack; returns (controller, tasks, q, build seconds)."""
    tasks, q, p = STACKS[stack][1](ts, N, seed)
    t0 = time.perf_counter()
    c = ts.Controller(N, **options)
    for _ in range(p):
        c.add_level()
    for task, level in tasks:
        c.add_task(task, level, gain=ts.gains.Constant(1.0))
    return c, tasks, q, time.perf_counter() - t0


def numpy_levels(tasks, q):
    """The stack's levels [(J, rate, 0.0)] from the tasks' .jacobian / .value (α = 1)."""
    by: Dict[int, List[Any]] = {}
    for task, level in tasks:
        by.setdefault(level, []).append((np.asarray(task.jacobian(q, 0.0)), -np.asarray(task.value(q, 0.0))))
    return [(np.vstack([j for j, _ in by[k]]), np.concatenate([r for _, r in by[k]]), 0.0) for k in sorted(by)]


# --------------------------------------------------------------------------
# (a) Experiment 1
# --------------------------------------------------------------------------


def part_a(ts, args, lines):
    q, x_o, targets = configuration(args.seed)
    c_cpp = experiment_stack(ts, q, x_o, targets)
    c_py = experiment_stack(ts, q, x_o, targets)
    c_cpp.step(T_BENCH, q)
    c_py.step(T_BENCH, q)
    B = 1000
    step = c_py.step
    res = interleaved({"cpp": lambda: cpp_batch(c_cpp, q, B, T_BENCH),
                       "py": lambda: py_batch(lambda: step(T_BENCH, q), B)},
                      args.batches_a, warmup=3)
    # the whole closed-loop run, interleaved with a run on a pre-loaded scenario
    scen = ts.load_scenario("exp1")
    wall: Dict[str, List[float]] = {"name": [], "pre": []}

    def run_name():
        t0 = time.perf_counter()
        r = ts.simulate("exp1")
        wall["name"].append(time.perf_counter() - t0)
        return r

    def run_pre():
        t0 = time.perf_counter()
        r = ts.simulate(scen)
        wall["pre"].append(time.perf_counter() - t0)
        return r

    r = run_name()  # warm-up
    wall["name"].clear()
    for k in range(args.sim_runs):
        for f in ((run_name, run_pre) if k % 2 == 0 else (run_pre, run_name)):
            f()
    n_ctrl = len(r.t)
    sim = scen.simulation
    n_int = int(round(sim.duration / sim.dt))
    step_wall = np.asarray(r.step_wall_time, dtype=float)
    lines += ["## (a) Experiment 1 (3 robots)", "",
              "Controller step: the stack of bench_controller.py (obstacle R1 > circle × 3 > goal × 3, TBG "
              f"gains, t = {T_BENCH} s); {args.batches_a} interleaved batches of {B} steps.",
              "", "| what | median | p90 |", "|---|---:|---:|",
              f"| step, C++ loop (`teamstack_bench.step_loop`) | {fmt_ns(med(res['cpp']))} | "
              f"{fmt_ns(p90(res['cpp']))} |",
              f"| step, Python call (`c.step(t, q)`) | {fmt_ns(med(res['py']))} | {fmt_ns(p90(res['py']))} |",
              f"| `teamstack.simulate(\"exp1\")` (YAML load + build + run) | {med(wall['name']):.4f} s | "
              f"{p90(wall['name']):.4f} s |",
              f"| `teamstack.simulate(scenario)` (pre-loaded scenario) | {med(wall['pre']):.4f} s | "
              f"{p90(wall['pre']):.4f} s |", ""]
    ok = med(wall["name"]) <= TARGET_SIM
    lines += [f"- simulate(\"exp1\"): {args.sim_runs} runs each, interleaved with the pre-loaded one; "
              f"{n_ctrl} control steps at 30 Hz and {n_int} RK4 integration steps of 1 ms (3 unicycles). "
              f"Target ≤ {TARGET_SIM} s: {'met' if ok else 'NOT met'}.",
              f"- the run's own per-step wall clock (`step_wall_time`, C++): median "
              f"{fmt_ns(1e9 * float(np.median(step_wall)))}, max {fmt_ns(1e9 * float(np.max(step_wall)))}.",
              ""]
    return {"sim_median_s": med(wall["name"]), "step_cpp_ns": med(res["cpp"]), "step_py_ns": med(res["py"])}


# --------------------------------------------------------------------------
# (b) scaling with N
# --------------------------------------------------------------------------

CTRL_METHODS: List[Tuple[str, str, Dict[str, Any], Tuple[str, ...], float]] = [
    # (key, label, controller options, stacks, limit [s] for one call)
    ("default", "default (auto path, split groups)", {}, ("exp2", "local"), 10.0),
    ("dense", 'path="dense"', {"path": "dense"}, ("exp2", "local"), 1.0),
    ("nosplit", "split_groups=False", {"split_groups": False}, ("exp2", "local"), 10.0),
    ("nosplit_dense", 'split_groups=False, path="dense"', {"split_groups": False, "path": "dense"},
     ("local",), 1.0),
]
PY_MAX_N = 1000  # the numpy levels are dense (m x 2N): 1.6 GB at N = 10000
PY_METHODS = [  # (key, label, limit [s])
    ("numpy", "numpy reference (eqs. 8-9, solve only)", 0.5),
    ("numpy_eval", "numpy: build levels via .jacobian/.value", 0.5),
    ("daqp", "DAQP hierarchical (Model update + solve)", 0.5),
]
LABELS = {k: lab for k, lab, *_ in CTRL_METHODS}
LABELS.update({k: lab for k, lab, _ in PY_METHODS})


def daqp_runner(levels):
    import daqp  # noqa: PLC0415

    A = np.ascontiguousarray(np.vstack([J for J, _, _ in levels]), dtype=np.float64)
    b = np.ascontiguousarray(np.concatenate([r for _, r, _ in levels]), dtype=np.float64)
    n = A.shape[1]
    sense = np.full(A.shape[0], 5, dtype=np.intc)
    bp = np.ascontiguousarray(np.concatenate([[0], np.cumsum([J.shape[0] for J, _, _ in levels])]), dtype=np.intc)
    model = daqp.Model()
    flag, _ = model.setup(np.eye(n), np.zeros(n), A, b, b.copy(), sense, break_points=bp)
    if flag < 0:
        raise RuntimeError(f"daqp setup exitflag {flag}")
    x, _, ef, info = model.solve()
    if ef <= 0:
        raise RuntimeError(f"daqp exitflag {ef}")

    def call():
        model.update(bupper=b)
        return model.solve()

    return call, np.asarray(x), f"exitflag {ef}, {info['iterations']} iterations"


def part_b(ts, args, lines, log):
    v: Any  # a batch's samples, then a median
    results = {}  # stack -> key -> {N: ns}
    extra: Dict[Any, Any] = {}    # stack -> N -> dict
    have_daqp = True
    try:
        import daqp  # noqa: F401, PLC0415
    except Exception as exc:  # pragma: no cover
        have_daqp = False
        lines.append(f"- DAQP unavailable: {exc}")
    for stack in ("exp2", "local"):
        res: Dict[str, Dict[int, float]] = {k: {} for k in LABELS}
        info = {}
        alive = {k: True for k in LABELS}
        last: Dict[str, Tuple[int, float]] = {}  # key -> (N, seconds per call)
        for N in args.sizes:
            log(f"(b) {stack} N = {N}")

            def allowed(key, limit):
                if not alive[key]:
                    return False
                if key in last:
                    n0, t0 = last[key]
                    if t0 * (N / n0) ** 3 > 4 * limit:
                        alive[key] = False
                        return False
                return True

            ctrls, tasks, q = {}, None, None
            row: Dict[str, Any] = {"build_s": {}, "delta": {}, "groups": None}
            qd_ref = None
            for key, _label, opts, stacks, limit in CTRL_METHODS:
                if stack not in stacks or not allowed(key, limit):
                    continue
                c, tasks, q, tb = build(ts, stack, N, args.seed, **opts)
                t0 = time.perf_counter()
                qd = np.asarray(c.step(0.0, q)).ravel()
                t1 = time.perf_counter() - t0
                row["build_s"][key] = tb
                if key == "default":
                    qd_ref = qd
                    d = c.diagnostics
                    row["groups"] = d.groups
                    row["levels"] = [(lv.rows, lv.rank) for lv in d.levels]
                else:
                    row["delta"][key] = float(np.max(np.abs(qd - qd_ref)))
                if t1 > limit:
                    alive[key] = False
                    row.setdefault("skipped", []).append(f"{key}: one step {t1:.2f} s > {limit} s")
                    del c
                    continue
                ctrls[key] = (c, t1)
            runs: Dict[str, Callable[..., float]] = {}
            for key, (c, t1) in ctrls.items():
                steps = max(1, int(args.batch_ns / max(t1 * 1e9, 1.0)))
                runs[key] = (lambda c=c, s=steps: cpp_batch(c, q, s, 0.0))
                last[key] = (N, t1)
            # python-side peers
            levels = None
            for key, _label, limit in PY_METHODS:
                if (key == "daqp" and not have_daqp) or N > PY_MAX_N:
                    continue
                if not allowed(key, limit):
                    continue
                if levels is None:
                    t0 = time.perf_counter()
                    levels = numpy_levels(tasks, q)
                    t_eval = time.perf_counter() - t0
                if key == "numpy":
                    t0 = time.perf_counter()
                    x = solve_hierarchy_numpy(levels)
                    t1 = time.perf_counter() - t0
                    fn: Callable[..., Any] = (lambda lv=levels: solve_hierarchy_numpy(lv))
                elif key == "numpy_eval":
                    x, t1 = None, t_eval
                    fn = (lambda: numpy_levels(tasks, q))
                else:
                    try:
                        fn, x, note = daqp_runner(levels)
                    except Exception as exc:  # pragma: no cover
                        alive[key] = False
                        row.setdefault("skipped", []).append(f"daqp: {exc}")
                        continue
                    info[(key, N)] = note
                    t0 = time.perf_counter()
                    fn()
                    t1 = time.perf_counter() - t0
                if x is not None:
                    row["delta"][key] = float(np.max(np.abs(np.asarray(x).ravel() - qd_ref)))
                if t1 > limit:
                    alive[key] = False
                    row.setdefault("skipped", []).append(f"{key}: one call {t1:.2f} s > {limit} s")
                    continue
                steps = max(1, int(args.batch_ns / max(t1 * 1e9, 1.0)))
                runs[key] = (lambda fn=fn, s=steps: py_batch(fn, s))
                last[key] = (N, t1)
            # batches: as many as fit in the time budget of the slowest method (at least 3)
            slow = max(last[k][1] * max(1, int(args.batch_ns / max(last[k][1] * 1e9, 1.0))) for k in runs)
            batches = int(min(args.batches, max(3, args.budget_s / max(slow, 1e-9))))
            samples = interleaved(runs, batches, warmup=1)
            for k, v in samples.items():
                res[k][N] = med(v)
            row["batches"] = batches
            extra.setdefault(stack, {})[N] = row
            del ctrls, runs
            gc.collect()
        results[stack] = res
        extra[stack]["info"] = info
    # ---- report
    fits = {}
    lines += ["## (b) Step time versus team size N", "",
              "C++ loop (`teamstack_bench.step_loop`) for the controllers; Python calls for numpy and DAQP "
              "(setup excluded). Median over interleaved batches; ratio = method / default at the same N; "
              "Δ = max |Δq̇| against the default controller's step. Undamped levels, constant gains "
              "(α = 1). \"—\": not run at that size (one call predicted or measured above the method's "
              "limit: 1 s for a dense controller step, 0.5 s for numpy / DAQP).", ""]
    for stack in ("exp2", "local"):
        res = results[stack]
        Ns = args.sizes
        lines += [f"### {STACKS[stack][0]}", ""]
        lines.append("| method | " + " | ".join(f"N = {N}" for N in Ns) + " | exponent (N ≥ 100) |")
        lines.append("|---|" + "---:|" * (len(Ns) + 1))
        for key in LABELS:
            if not res[key]:
                continue
            e = fit_exponent(sorted(res[key]), [res[key][n] for n in sorted(res[key])])
            fits[(stack, key)] = e
            cells = []
            for N in Ns:
                v = res[key].get(N)
                if v is None:
                    cells.append("—")
                elif key == "default":
                    cells.append(fmt_ns(v))
                else:
                    cells.append(f"{fmt_ns(v)} ({v / res['default'][N]:.2g}×)")
            lines.append(f"| {LABELS[key]} | " + " | ".join(cells) + f" | {'—' if e is None else f'{e:.2f}'} |")
        lines.append("")
        # details per N
        lines.append("| N | groups | levels (rows, rank) | build s (default) | batches | max Δq̇ vs default |")
        lines.append("|---:|---:|---|---:|---:|---|")
        for N in Ns:
            row = extra[stack][N]
            deltas = ", ".join(f"{k} {v:.1e}" for k, v in row["delta"].items())
            lines.append(f"| {N} | {row['groups']} | {row.get('levels')} | {row['build_s'].get('default', 0):.3f} | "
                         f"{row['batches']} | {deltas or '—'} |")
        lines.append("")
        notes = []
        for N in Ns:
            for s in extra[stack][N].get("skipped", []):
                notes.append(f"N = {N}: {s}")
        for (key, N), note in extra[stack]["info"].items():
            if N == max(n for (k, n) in extra[stack]["info"] if k == key):
                notes.append(f"DAQP at N = {N}: {note}")
        e = fits.get((stack, "default"))
        notes.append(f"default path exponent (N ≥ 100): {e:.2f}; target ≤ {TARGET_EXPONENT}: "
                     f"{'met' if e is not None and e <= TARGET_EXPONENT else 'NOT met'}")
        if stack == "exp2":
            for N, tgt in ((1000, TARGET_1000), (10000, TARGET_10000)):
                if N in res["default"]:
                    v = res["default"][N]
                    notes.append(f"N = {N}: {fmt_ns(v)}, target ≤ {fmt_ns(tgt)}: {'met' if v <= tgt else 'NOT met'}")
            notes.append("the team is one group (global tasks over all robots): split_groups=False is the same "
                         "problem, and path=\"dense\" is one dense hierarchy")
        else:
            notes.append("every robot is its own group: the default solves N groups of 2 columns "
                         "(dense per group, the auto path uses the structured one for groups of more "
                         "than 8 robots); split_groups=False solves one group of N robots with the "
                         "structured path")
        lines += [f"- {s}" for s in notes] + [""]
    return results, fits, extra


def plot(results, fits, sizes, path):
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    marks = {"default": "o-", "dense": "s--", "nosplit": "^-", "nosplit_dense": "v--",
             "numpy": "x:", "numpy_eval": "+:", "daqp": "d-."}
    for ax, stack in zip(axes, ("exp2", "local")):
        res = results[stack]
        for key, lab in LABELS.items():
            if not res.get(key):
                continue
            Ns = sorted(res[key])
            e = fits.get((stack, key))
            ax.loglog(Ns, [res[key][n] / 1e9 for n in Ns], marks.get(key, "o-"),
                      label=f"{lab} (k = {e:.2f})" if e is not None else lab, lw=2 if key == "default" else 1)
        n0 = np.array([min(sizes), max(sizes)], dtype=float)
        t0 = res["default"][min(sizes)] / 1e9
        ax.loglog(n0, t0 * n0 / n0[0], color="0.7", lw=0.8, label="∝ N (reference slope)")
        if stack == "exp2":
            ax.axhline(1e-3, color="r", lw=0.6, ls=":")
            ax.axhline(1e-2, color="r", lw=0.6, ls=":")
        ax.set_title(STACKS[stack][0], fontsize=9)
        ax.set_xlabel("robots N")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("time per step / call [s]")
    fig.suptitle("teamstack step time vs team size (log-log; k: fitted exponent over N ≥ 100)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------
# (c) transitions: one coupled group vs independent groups
# --------------------------------------------------------------------------


def transition_controller(ts, layout, n_tr, seed, N=10):
    T, G = ts.tasks, ts.gains
    q, rng = team_positions(N, seed)
    c = ts.Controller(N)
    for _ in range(3):
        c.add_level()
    for i in range(N):
        ctr = q[i] + rng.uniform(-1.0, 1.0, 2)
        c.add_task(T.Circle(i, (float(ctr[0]), float(ctr[1])), 1.0, name=f"circle{i}"), 1, gain=G.Constant(1.0))
    goal_level = 2
    if layout == "coupled":
        c.add_task(T.Mean((0.0, 0.0), name="mean"), 2, gain=G.Constant(1.0))
        goal_level = 3
    for k in range(n_tr):
        robot = 0 if layout == "one robot" else k % N
        g = rng.uniform(-3, 3, 2)
        insert_at(c, T.Goal(robot, (float(g[0]), float(g[1])), name=f"goal{k}"), goal_level,
                  float(rng.uniform(0.2, 0.8)), G.Constant(1.0))
    return c, q


def part_c(ts, args, lines, log):
    layouts = ["one robot", "coupled", "spread"]
    title = {"one robot": "all on robot 0", "coupled": "robots 0..n_tr−1, coupled by a mean over the team",
             "spread": "robots 0..n_tr−1, independent"}
    lines += ["## (c) Tasks in transition: one coupled group vs independent groups", "",
              "10 robots, a circle per robot on level 1; n_tr goals being inserted (held mid-ramp, "
              "a ∈ [0.2, 0.8]) on the goal level. Layouts: " +
              "; ".join(f"**{k}**: {v}" for k, v in title.items()) +
              " (the coupled layout has a mean task over the 10 robots on level 2 and the goals on "
              "level 3). C++ loop, interleaved batches.", "",
              "| n_tr | " + " | ".join(f"{k}: groups / restricted / time" for k in layouts) +
              " | coupled ÷ spread | one robot ÷ spread |",
              "|---:|" + "---|" * len(layouts) + "---:|---:|"]
    out = {}
    for n_tr in range(1, args.max_ntr + 1):
        log(f"(c) n_tr = {n_tr}")
        runs, diag = {}, {}
        for lay in layouts:
            c, q = transition_controller(ts, lay, n_tr, args.seed)
            t0 = time.perf_counter()
            c.step(T_BENCH, q)
            t1 = time.perf_counter() - t0
            d = c.diagnostics
            assert d.n_transition == n_tr, (lay, n_tr, d.n_transition)
            diag[lay] = d
            steps = max(1, int(args.batch_ns / 4 / max(t1 * 1e9, 1.0)))
            runs[lay] = (lambda c=c, q=q, s=steps: cpp_batch(c, q, s, T_BENCH))
        s = interleaved(runs, args.batches_c, warmup=1)
        m = {k: med(v) for k, v in s.items()}
        out[n_tr] = (m, {k: (d.groups, d.restricted_solves, d.solve_count) for k, d in diag.items()})
        cells = [f"{diag[k].groups} / {diag[k].restricted_solves} / {fmt_ns(m[k])}" for k in layouts]
        lines.append(f"| {n_tr} | " + " | ".join(cells) +
                     f" | {m['coupled'] / m['spread']:.1f}× | {m['one robot'] / m['spread']:.1f}× |")
    lines += ["",
              "- restricted solves: Σ over groups of 2^|U_g| − 1 (2^n_tr − 1 in one coupled group, n_tr "
              "when each goal is in its own group).", ""]
    return out


# --------------------------------------------------------------------------
# (d) memory, one subprocess per configuration
# --------------------------------------------------------------------------


def _status():
    d = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(("VmRSS:", "VmHWM:")):
                k, v = line.split(":")
                d[k] = int(v.split()[0]) * 1024
    return d


def mem_child(spec):
    import tracemalloc  # noqa: PLC0415

    import teamstack as ts  # noqa: PLC0415

    cfg = json.loads(spec)
    # the task objects are made inside the measured region (they are part of a controller)
    gc.collect()
    hwm_before = _status()["VmHWM"]
    maxrss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    reset = True
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM to the current RSS
    except OSError:
        reset = False
    s0 = _status()
    tracemalloc.start()
    t0 = time.perf_counter()
    c, tasks, q, _ = build(ts, cfg["stack"], cfg["N"], cfg["seed"], **cfg["options"])
    del tasks
    gc.collect()
    t_build = time.perf_counter() - t0
    s1 = _status()
    py_built, _ = tracemalloc.get_traced_memory()
    t0 = time.perf_counter()
    for k in range(cfg["steps"]):
        c.step(0.01 * k, q)
    t_step = (time.perf_counter() - t0) / cfg["steps"]
    s2 = _status()
    py_now, py_peak = tracemalloc.get_traced_memory()
    tm_overhead = tracemalloc.get_tracemalloc_memory()
    print(json.dumps({"rss0": s0["VmRSS"], "hwm_before_reset": hwm_before, "hwm0": s0["VmHWM"],
                      "rss_built": s1["VmRSS"], "hwm_built": s1["VmHWM"],
                      "rss_stepped": s2["VmRSS"], "hwm_stepped": s2["VmHWM"], "py_built": py_built,
                      "py_now": py_now, "py_peak": py_peak, "tracemalloc_overhead": tm_overhead,
                      "maxrss0": maxrss0,
                      "maxrss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "hwm_reset": reset,
                      "build_s": t_build, "step_s": t_step, "groups": c.diagnostics.groups}))


def part_d(args, lines, log):
    configs: List[Tuple[str, Dict[str, Any], str]] = [("exp2", {}, "default"), ("local", {}, "default")]
    if not args.quick:
        configs += [("local", {"split_groups": False}, "split_groups=False"),
                    ("exp2", {"path": "dense"}, 'path="dense"')]
    sizes = [1000, 10000]
    rows: List[Tuple[str, str, int, Any, Any]] = []
    for stack, opts, label in configs:
        for N in sizes:
            if opts.get("path") == "dense" and N > 1000:
                continue
            log(f"(d) {stack} {label} N = {N}")
            steps = 1 if opts.get("path") == "dense" else 3
            spec = json.dumps({"stack": stack, "N": N, "seed": args.seed, "options": opts, "steps": steps})
            p = subprocess.run([sys.executable, __file__, "--_mem-child", spec], capture_output=True, text=True,
                               timeout=900)
            if p.returncode != 0:
                rows.append((stack, label, N, None, p.stderr.strip().splitlines()[-1:]))
                continue
            rows.append((stack, label, N, json.loads(p.stdout.strip().splitlines()[-1]), None))
    lines += ["## (d) Memory", "",
              "One subprocess per configuration: VmHWM reset (/proc/self/clear_refs) after imports, then "
              "build the controller (tasks created from Python) and run 3 steps (1 for the dense path). "
              "RSS growth and peak "
              "(VmHWM) growth are relative to the RSS before building; tracemalloc's own bookkeeping is "
              "subtracted from them. Python-side = bytes allocated by Python (task wrappers etc.) still "
              "alive after the steps.", "",
              "| stack | controller | N | RSS before | RSS growth, built | RSS growth, stepped | peak growth "
              "| bytes / robot (peak) | Python-side | ru_maxrss before → after | build s | step s |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    per_robot: Dict[Any, Any] = {}
    for stack, label, N, r, err in rows:
        if r is None:
            lines.append(f"| {stack} | {label} | {N} | failed: {err} | | | | | | | | |")
            continue
        ov = r["tracemalloc_overhead"]
        g_built = r["rss_built"] - r["rss0"] - ov
        g_step = r["rss_stepped"] - r["rss0"] - ov
        g_peak = r["hwm_stepped"] - r["rss0"] - ov
        per_robot[(stack, label, N)] = g_peak / N
        per_robot[(stack, label, N, "peak")] = g_peak
        lines.append(f"| {stack} | {label} | {N} | {r['rss0'] / 2**20:.1f} MiB | {g_built / 2**20:.1f} MiB | "
                     f"{g_step / 2**20:.1f} MiB | {g_peak / 2**20:.1f} MiB | {g_peak / N:,.0f} | "
                     f"{r['py_now'] / 2**20:.2f} MiB | {r['maxrss0'] / 2**20:.0f} → {r['maxrss'] / 2**20:.0f} MiB | "
                     f"{r['build_s']:.2f} | {r['step_s']:.4f} |")
    lines.append("")
    for stack, _opts, label in configs:
        a, b = per_robot.get((stack, label, 1000)), per_robot.get((stack, label, 10000))
        if a and b:
            marginal = (per_robot[(stack, label, 10000, "peak")] - per_robot[(stack, label, 1000, "peak")]) / 9000
            lines.append(f"- {stack}, {label}: {a:,.0f} B/robot at N = 1000, {b:,.0f} at N = 10000 "
                         f"(ratio {b / a:.2f}: {'O(N)' if b / a < 1.5 else 'NOT O(N)'}); marginal "
                         f"{marginal:,.0f} B per added robot between 1000 and 10000")
    lines += ["- bytes / robot at N = 1000 include a fixed part (allocator arenas, the module's first "
              "allocations), hence the higher figure than at N = 10000",
              "- ru_maxrss (getrusage) cannot be reset: it starts from the high-water mark the child "
              "inherits at spawn, so it moves only when the child exceeds it; the VmHWM columns are the "
              "measurement",
              "- build s includes tracemalloc's slowdown of the Python-side task creation", ""]
    return rows


# --------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes, batches and runs (about a minute)")
    ap.add_argument("--save", action="store_true", help="write the scaling plot to bench/results/scaling.png")
    ap.add_argument("--plot", type=Path, default=None, help="write the scaling plot here instead")
    ap.add_argument("--out", type=Path, default=None, help="also write the markdown report to this file")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--_mem-child", dest="mem_child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.mem_child:
        mem_child(args.mem_child)
        return 0
    try:
        import teamstack as ts
    except Exception as exc:
        print(f"import teamstack failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    if args.quick:
        args.sizes = [10, 100, 1000, 10000]
        args.batches, args.batches_a, args.batches_c, args.sim_runs = 7, 15, 7, 3
        args.batch_ns, args.budget_s, args.max_ntr = 5e6, 0.4, 10
    else:
        args.sizes = [10, 30, 100, 300, 1000, 3000, 10000]
        args.batches, args.batches_a, args.batches_c, args.sim_runs = 21, 50, 21, 9
        args.batch_ns, args.budget_s, args.max_ntr = 2e7, 2.0, 10
    t_start = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:6.1f} s] {msg}", file=sys.stderr, flush=True)

    lines = ["# Scaling benchmark (bench_scale.py" + (" --quick" if args.quick else "") + ")", ""]
    lines += [f"- {s}" for s in machine_info()]
    lines.append(f"- teamstack from {ts.__file__}; seed {args.seed}")
    threads = {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS") if k in os.environ}
    lines.append(f"- BLAS threads (numpy peers): {threads}; the teamstack core is single-threaded")
    try:
        lines.append(f"- load average at start: {os.getloadavg()[0]:.2f} (other processes share the machine)")
    except OSError:
        pass
    lines.append("")
    # (d) runs first, while this process is still small: a child's ru_maxrss starts from the
    # parent's RSS at spawn time (Linux carries the high-water mark across fork + exec)
    lines_a: List[str] = []
    lines_b: List[str] = []
    lines_c: List[str] = []
    lines_d: List[str] = []
    part_d(args, lines_d, log)
    log("(a) Experiment 1")
    part_a(ts, args, lines_a)
    results, fits, extra = part_b(ts, args, lines_b, log)
    part_c(ts, args, lines_c, log)
    lines += lines_a + lines_b + lines_c + lines_d
    lines.append(f"Total benchmark wall time: {time.perf_counter() - t_start:.0f} s.")
    report = "\n".join(lines) + "\n"
    print(report, end="")
    plot_path = args.plot or (HERE / "results" / "scaling.png" if args.save else None)
    if plot_path:
        plot(results, fits, args.sizes, plot_path)
        print(f"\nplot written to {plot_path}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(report)
        print(f"report written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
