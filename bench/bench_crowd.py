"""The antipodal crowd (bundled crowd<N> scenarios) with teamstack's limits and barrier
pair avoidance, beside the Robotarium's barrier certificates (package
robotarium-python-simulator, module rps: create_single_integrator_barrier_certificate,
a cvxopt QP, with its si_to_uni mapping) on the same crowd; controller step times at
N = 100 and 1000; the crowds with their pair avoidance as one PairAvoidanceSet and as
one task per pair (scenario build time and run metrics); a chain of pair-avoidance tasks
over goals (step time and exponent, the equality chain with and without the structured
path's sparse components).

    python3 bench/bench_crowd.py               # N = 8, 16, 32 (a few minutes)
    python3 bench/bench_crowd.py --full        # also N = 64
    python3 bench/bench_crowd.py --only-chain  # only the set-versus-pairs and chain tables
    python3 bench/bench_crowd.py --only-deficient  # only the rank-deficient chain/ring/lattice table

With --save, writes bench/results/crowd.txt and the figures bench/results/crowd/*.png.

rps caps the speed of its single-integrator commands at 0.2 m/s (its own assertion,
the Robotarium's robots); teamstack runs the crowd twice: with the Create wheel limits
only (0.5 m/s wheels) and with max_speed 0.2 m/s as well, for a like-for-like
comparison. Arrival: every robot's controlled point within 5 cm of its antipode.
Collisions: body discs (axle centres, Create 2 radius 0.1695 m) overlapping.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from _common import machine_info, save_report  # noqa: E402
from make_crowd import crowd_text, ring_radius  # noqa: E402

import teamstack as ts  # noqa: E402
from teamstack import _core  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"
ARRIVE = 0.05


def crowd_metrics(t, B, axle, goals, qdot, radius):
    """contacts (events incl. initial), min body clearance, arrival time, largest change."""
    K, N = axle.shape[:2]
    d = np.linalg.norm(axle[:, :, None, :] - axle[:, None, :, :], axis=3) - 2 * radius
    iu = np.triu_indices(N, 1)
    clr = d[:, iu[0], iu[1]]
    inside = clr < 0
    contacts = int(inside[0].sum() + (inside[1:] & ~inside[:-1]).sum())
    err = np.linalg.norm(B - goals[None], axis=2)
    arrived = err < ARRIVE
    if np.all(arrived.any(axis=0)):
        arrival = float(max(t[np.argmax(arrived[:, i])] for i in range(N)))
    else:
        arrival = None
    dv = float(np.linalg.norm(np.diff(qdot, axis=0), axis=2).max())
    return contacts, float(clr.min()), arrival, dv, int(arrived[-1].sum())


def run_teamstack(n, max_speed=None, control_period=None):
    text = crowd_text(n)
    if max_speed is not None:
        text = text.replace("limits: {max_acceleration: 1.0}",
                            f"limits: {{max_acceleration: 1.0, max_speed: {max_speed}}}")
    spec = ts.scenario.parse_scenario(text, name=f"crowd{n}")
    if max_speed is not None:  # slower: more time to arrive
        spec = spec.with_overrides({"simulation.duration": math.ceil(2 * ring_radius(n) / (0.7 * max_speed) + 25)})
    if control_period is not None:
        spec = spec.with_overrides({"simulation.control_period": control_period, "simulation.dt": control_period / 33})
    r = ts.simulate(spec)
    goals = np.array([tk.params["target"] for tk in spec.tasks if tk.kind == "goal"])
    m = crowd_metrics(r.t, r.q, r.pose[:, :, :2], goals, r.qdot, spec.robots[0].radius)
    return m, r.step_wall_time, r.summary["saturation"]["robot_ticks"], (r.t, r.pose[:, :, :2])


def run_rps(n, duration=None):
    from rps.utilities.barrier_certificates import create_single_integrator_barrier_certificate
    from rps.utilities.transformations import create_si_to_uni_mapping

    spec = ts.scenario.parse_scenario(crowd_text(n), name=f"crowd{n}")
    rob = spec.robots[0]
    b, L, w, rad = rob.lookahead, rob.axle_length, rob.max_wheel_speed, rob.radius
    assert L is not None and w is not None  # a unicycle with wheel limits
    poses = np.array([r.pose for r in spec.robots], float)          # (N, 3) axle centres
    goals = np.array([tk.params["target"] for tk in spec.tasks if tk.kind == "goal"])
    cert = create_single_integrator_barrier_certificate(barrier_gain=100, safety_radius=2 * (rad + b) + 0.05,
                                                        magnitude_limit=0.2)
    si_to_uni, _ = create_si_to_uni_mapping(projection_distance=b, angular_velocity_limit=2 * w / L)
    dt = spec.simulation.control_period
    T = duration or math.ceil(2 * ring_radius(n) / 0.14 + 25)
    K = int(T / dt) + 1
    ts_, Bs, axles, cmds, steps, sat = [], [], [], [], [], 0
    from cvxopt import solvers
    solvers.options["show_progress"] = False
    for k in range(K):
        B = poses[:, :2] + b * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
        dxi = 1.0 * (goals - B).T                                     # the same goal gain (alpha 1)
        t0 = time.perf_counter()
        dxi = cert(dxi.copy(), B.T.copy())
        steps.append(time.perf_counter() - t0)
        dxu = si_to_uni(dxi, poses.T.copy())                          # (2, N): v, omega
        v, om = dxu[0], dxu[1]
        vr, vl = v + om * L / 2, v - om * L / 2
        peak = np.maximum(np.abs(vr), np.abs(vl))
        over = peak > w * (1 + 1e-9)
        sat += int(over.sum())
        scale = np.where(over, w / np.maximum(peak, 1e-300), 1.0)
        vr, vl = vr * scale, vl * scale
        ts_.append(k * dt)
        Bs.append(B)
        axles.append(poses[:, :2].copy())
        cmds.append(dxi.T.copy())
        v, om = (vr + vl) / 2, (vr - vl) / L
        th = poses[:, 2]
        # exact arc over the period
        small = np.abs(om) < 1e-12
        om_s = np.where(small, 1.0, om)
        dx = np.where(small, v * dt * np.cos(th), v / om_s * (np.sin(th + om * dt) - np.sin(th)))
        dy = np.where(small, v * dt * np.sin(th), -v / om_s * (np.cos(th + om * dt) - np.cos(th)))
        poses = np.column_stack([poses[:, 0] + dx, poses[:, 1] + dy, th + om * dt])
    m = crowd_metrics(np.array(ts_), np.array(Bs), np.array(axles), goals, np.array(cmds), rad)
    return m, np.array(steps), sat, (np.array(ts_), np.array(axles))


def _crowd_controller(n, q, goals):
    c = _core.Controller(n)
    c.add_level()
    c.add_level()
    p = _core.RobotParams.preset("create2")
    c.set_robot_model(p)
    c.set_limits(_core.RobotLimits(max_acceleration=1.0))
    c.add_task(_core.PairAvoidanceSet(None, 0.05, [p.footprint_radius], name="apart"), 1, barrier=2.0)
    for i in range(n):
        c.add_task(_core.Goal(i, tuple(goals[i]), name=f"g{i}"), 2, gain=_core.Constant(1.0))
    return c


def _disc(n, rng, gap=0.9):
    """n points in a disc at the ring's neighbour spacing (the crowded middle), at least 0.6 m apart."""
    radius = gap * math.sqrt(n) / 2
    pts = np.empty((0, 2))
    while len(pts) < n:
        c = rng.uniform(-radius, radius, 2)
        if c @ c <= radius * radius and (len(pts) == 0 or np.min(np.hypot(*(pts - c).T)) > 0.6):
            pts = np.vstack([pts, c])
    return pts


def _ring(n):
    """The bundled crowd's start: n points on the ring, each bound for its antipode."""
    R = ring_radius(n)
    a = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([R * np.cos(a), R * np.sin(a)])
    return ring, -ring


def _crowd_start(n, start):
    """The crowd's start and goals: "ring" (the bundled ring, each robot bound for its antipode)
    or "disc" (the dense disc of seed n, each robot bound for the point opposite the centre)."""
    if start == "ring":
        return _ring(n)
    disc = _disc(n, np.random.default_rng(n))
    return disc, -disc


def _closed_loop(n, q0, goals, steps, desc=None):
    """The crowd controller stepped over `steps` periods (points integrated, headings along the
    motion): per step (wall time, CPU time, diagnostics)."""
    c = _crowd_controller(n, q0, goals)
    q = q0.copy()
    th = np.arctan2(goals[:, 1] - q[:, 1], goals[:, 0] - q[:, 0])
    for k in tqdm(range(steps), desc=desc, disable=desc is None):
        t0, c0 = time.perf_counter(), time.thread_time()
        u = c.step(0.033 * k, q, headings=th)
        per, cpu = time.perf_counter() - t0, time.thread_time() - c0
        yield per, cpu, c.diagnostics
        u = u.reshape(-1, 2)
        q = q + 0.033 * u
        moving = np.linalg.norm(u, axis=1) > 1e-3
        th = np.where(moving, np.arctan2(u[:, 1], u[:, 0]), th)


def step_timing(n, steps):
    """Controller step of the crowd (one PairAvoidanceSet, goals, Create limits) over a closed
    loop of `steps` periods (points integrated, headings along the motion), from the ring and
    from a dense disc: median and max step time (CPU: median, 99th percentile, max), kept/dropped
    rows, groups, fallbacks."""
    out = {}
    for label, start in (("ring start", "ring"), ("dense disc", "disc")):
        q0, goals = _crowd_start(n, start)
        per, cpu, kept, dropped, groups, iters, fallbacks, reasons = [], [], [], [], [], [], 0, set()
        for wall, thread, d in _closed_loop(n, q0, goals, steps):
            per.append(wall)
            cpu.append(thread)
            kept.append(d.barrier_rows)
            dropped.append(d.dropped_barrier_rows)
            groups.append(d.groups)
            iters.append(d.limit_levels[0].iterations)
            fallbacks += d.fast_fallbacks
            if d.fast_fallbacks:
                reasons.add(d.fast_fallback_reason)
        out[label] = dict(median=float(np.median(per)), max=float(np.max(per)), cpu_median=float(np.median(cpu)),
                          cpu_p99=float(np.percentile(cpu, 99)),
                          cpu_max=float(np.max(cpu)), kept=float(np.mean(kept)), dropped=float(np.mean(dropped)),
                          groups=float(np.mean(groups)), fallbacks=fallbacks, reasons=", ".join(sorted(reasons)),
                          iters_median=float(np.median(iters)), iters_slowest=int(iters[int(np.argmax(cpu))]))
    return out


def jam_table(n, steps=None, slowest=10, start="ring", save=False):
    """The crowd run through its jam: from the bundled ring (by default about 22 R periods, R the
    ring radius: the robots meet in the middle once) or from the dense disc (by default 300
    periods: every robot pushes through the crowded middle, a jam that lasts). The step-time
    summary, per window of steps (CPU median, p99, max; barrier rows kept; block-QP
    subproblems), and the slowest steps, each with its least-violation flag and any fallback
    with its reason. With save, a figure of the CPU time per step (bench/results/crowd/)."""
    q0, goals = _crowd_start(n, start)
    steps = steps or (int(math.ceil(22 * ring_radius(n))) + 30 if start == "ring" else 300)
    rows = []
    for k, (_, cpu, d) in enumerate(_closed_loop(n, q0, goals, steps, desc=f"{start} N={n}")):
        rows.append((cpu, k, d.least_violation, d.fast_fallbacks, d.fast_fallback_reason if d.fast_fallbacks else "",
                     d.barrier_rows, d.limit_levels[0].iterations if d.limit_levels else 0))
    cpu = np.array([r[0] for r in rows])
    window = max(50, 50 * round(steps / 500))  # about ten windows
    kept = np.array([r[5] for r in rows])
    sub = np.array([r[6] for r in rows])
    what = "ring" if start == "ring" else "dense disc"
    lines = [f"## The N = {n} {what} through its jam ({steps} steps, CPU per step)", "",
             f"median {np.median(cpu) * 1e3:.3f} ms, p99 {np.percentile(cpu, 99) * 1e3:.3f} ms, "
             f"max {cpu.max() * 1e3:.3f} ms; least-violation steps {sum(r[2] for r in rows)}, "
             f"fallbacks {sum(r[3] for r in rows)}", "",
             "| steps | CPU median [ms] | CPU p99 [ms] | CPU max [ms] | barrier rows kept (mean) | "
             "block-QP subproblems (median) |", "|---|---|---|---|---|---|"]
    for a in range(0, steps, window):
        b = min(steps, a + window)
        w = cpu[a:b] * 1e3
        lines.append(f"| {a}–{b - 1} | {np.median(w):.3f} | {np.percentile(w, 99):.3f} | {w.max():.3f} | "
                     f"{kept[a:b].mean():.0f} | {np.median(sub[a:b]):.0f} |")
    lines += ["", "| step | CPU [ms] | least violation | fallback (why) |", "|---|---|---|---|"]
    for c, k, lv, fb, why, _, _ in sorted(rows, reverse=True)[:slowest]:
        lines.append(f"| {k} | {c * 1e3:.3f} | {'yes' if lv else ''} | {f'{fb} ({why})' if fb else ''} |")
    if save:
        path = OUT / "crowd" / f"jam_{start}{n}.png"
        jam_figure(cpu, kept, f"N = {n}, {what}", path)
        lines += ["", f"figure: {path.relative_to(OUT.parent.parent)}"]
    return lines


def jam_figure(cpu, kept, title, path):
    """CPU time per step (log scale, with the 30 Hz control period) beside the barrier rows the
    step kept."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(cpu * 1e3, lw=0.8, color="C0", label="CPU per step")
    ax.axhline(33.0, ls=":", color="0.4", lw=1.0, label="control period (33 ms)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("control step (30 Hz)")
    ax.set_ylabel("CPU per step [ms]", color="C0")
    ax2 = ax.twinx()
    ax2.plot(kept, lw=0.8, color="C1")
    ax2.set_ylabel("barrier rows kept", color="C1")
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def rps_step_timing(n, steps):
    """The Robotarium's certificate on the same ring start (its cvxopt QP over every pair)."""
    from cvxopt import solvers
    from rps.utilities.barrier_certificates import create_single_integrator_barrier_certificate
    solvers.options["show_progress"] = False
    p = _core.RobotParams.preset("create2")
    cert = create_single_integrator_barrier_certificate(barrier_gain=100,
                                                        safety_radius=2 * p.footprint_radius + 0.05,
                                                        magnitude_limit=0.2)
    q, goals = _crowd_start(n, "ring")
    per = []
    for _ in range(steps):
        dxi = (goals - q).T.copy()
        t0 = time.perf_counter()
        dxi = cert(dxi, q.T.copy())
        per.append(time.perf_counter() - t0)
        q = q + 0.033 * np.asarray(dxi).T
    return float(np.median(per)), float(np.max(per))


def step_table():
    """The step-timing table's lines (300 steps at N = 100 and 1000: at N = 1000 far enough into the
    dense disc for its jam to have built up)."""
    lines = ["## Controller step of the crowd (one PairAvoidanceSet in barrier form, a goal per robot, "
             "Create wheel and acceleration limits), closed loop, from Python", "",
             "| N | start | steps | step median [ms] | step max [ms] | CPU median [ms] | CPU p99 [ms] | CPU max [ms] | "
             "QP iterations median / slowest step | rows kept / dropped (mean) | groups (mean) | fallbacks (why) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in tqdm((100, 1000), desc="step timing"):
        steps = 300
        for label, r in step_timing(n, steps).items():
            why = f" ({r['reasons']})" if r["fallbacks"] else ""
            lines.append(f"| {n} | {label} | {steps} | {r['median'] * 1e3:.3f} | {r['max'] * 1e3:.3f} | "
                         f"{r['cpu_median'] * 1e3:.3f} | {r['cpu_p99'] * 1e3:.3f} | {r['cpu_max'] * 1e3:.3f} | "
                         f"{r['iters_median']:.0f} / {r['iters_slowest']} | {r['kept']:.0f} / {r['dropped']:.0f} | "
                         f"{r['groups']:.1f} | {r['fallbacks']}{why} |")
    return lines


def least_violation_table(n=100, steps=300):
    """The N = n ring start closed loop (as step_timing) twice in one run: the least-violation
    step off (the group falls back to the lexicographic solver when the rows cannot all hold,
    "before") and on ("after"); CPU time of the process per step."""
    ring, _ = _crowd_start(n, "ring")
    lines = [f"## N = {n} ring start, {steps} steps: the steps whose limits and barriers cannot all hold", "",
             "| least-violation step | CPU median [ms] | CPU max [ms] | wall max [ms] | fallbacks | "
             "least-violation steps | slowest steps (step: CPU ms) | NaN |", "|---|---|---|---|---|---|---|---|"]
    for label, on in tqdm((("off (before)", False), ("on (after)", True)), desc="least violation"):
        c = _crowd_controller(n, ring, -ring)
        c.set_fast_least_violation(on)
        q, goals = ring.copy(), -ring
        th = np.arctan2(goals[:, 1] - q[:, 1], goals[:, 0] - q[:, 0])
        cpu: list[float] = []
        wall: list[float] = []
        fb, lv, nan = 0, 0, False
        for k in range(steps):
            t0, c0 = time.perf_counter(), time.process_time()
            u = c.step(0.033 * k, q, headings=th)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            fb += c.diagnostics.fast_fallbacks
            lv += c.diagnostics.least_violation
            nan = nan or not bool(np.all(np.isfinite(u)))
            u = u.reshape(-1, 2)
            q = q + 0.033 * u
            moving = np.linalg.norm(u, axis=1) > 1e-3
            th = np.where(moving, np.arctan2(u[:, 1], u[:, 0]), th)
        slow = ", ".join(f"{i}: {cpu[i] * 1e3:.1f}" for i in sorted(range(steps), key=lambda i: -cpu[i])[:3])
        lines.append(f"| {label} | {np.median(cpu) * 1e3:.3f} | {max(cpu) * 1e3:.1f} | {max(wall) * 1e3:.1f} | {fb} | "
                     f"{lv} | {slow} | {nan} |")
    return lines


def _two_level_controller(n, dense):
    """A controller of n robots with two levels; dense: sparse_rows=0 (coupled components
    factored densely, as before the sparse components)."""
    c = _core.Controller(n, sparse_rows=0) if dense else _core.Controller(n)
    c.add_level()
    c.add_level()
    return c


def chain_timing(sizes=(50, 100, 200, 400), repeats=3, before_max=400):
    """A chain of pair tasks over goals, N = 50 .. 400: the pair tasks as equality tasks
    (level 1, structured path) with the sparse factorization of the chain's rows
    (docs/design.md#structure, the default) and without it (sparse_rows=0: the dense
    factorization of the coupled component, as before; only up to `before_max` robots), and
    as barriers with speed limits (the goals squeeze the chain, so every barrier binds; block
    QP). Median step time of each, the largest difference of the two equality answers, and
    the fitted exponents (median of `repeats` steps before, of 7 x `repeats` otherwise)."""
    rows = []
    for n in sizes:
        times, answers = [], []
        for mode in ("before", "after", "barrier"):
            if mode == "before" and n > before_max:
                times.append(float("nan"))
                continue
            c = _two_level_controller(n, dense=mode == "before")
            q = np.column_stack([np.arange(n) * 0.3, np.zeros(n)])
            barrier = mode == "barrier"
            if barrier:
                c.set_limits(_core.RobotLimits(max_speed=0.5))
            for i in range(n - 1):
                if barrier:
                    c.add_task(_core.PairAvoidance(i, i + 1, 0.2, name=f"p{i}"), 1, barrier=2.0)
                else:
                    c.add_task(_core.PairAvoidance(i, i + 1, 0.2, name=f"p{i}"), 1, gain=_core.Constant(1.0))
            for i in range(n):
                target = (i * (0.15 if barrier else 0.3), 1.0)
                c.add_task(_core.Goal(i, target, name=f"g{i}"), 2, gain=_core.Constant(1.0))
            c.step(0.0, q)
            per = []
            for k in range(repeats if mode == "before" else 7 * repeats):  # the fast ones: more samples
                t0 = time.perf_counter()
                u = c.step(0.01 * (k + 1), q)
                per.append(time.perf_counter() - t0)
            if barrier:
                assert c.diagnostics.fast_groups >= 1 and c.diagnostics.fast_fallbacks == 0
            else:
                answers.append(np.asarray(u))
            times.append(float(np.median(per)))
        diff = float(np.abs(answers[0] - answers[1]).max()) if len(answers) == 2 else float("nan")
        rows.append((n, *times, diff))
    ns = np.array([r[0] for r in rows], float)

    def slope(col):
        y = np.array([r[col] for r in rows])
        ok = np.isfinite(y)
        return float(np.polyfit(np.log(ns[ok][-3:]), np.log(y[ok][-3:]), 1)[0])

    return rows, [slope(1), slope(2), slope(3)]


def _jittered_lattice(side, rng):
    """side × side positions on a 0.3 m square lattice, each coordinate jittered by ±3 cm."""
    return np.array([(0.3 * i + rng.uniform(-0.03, 0.03), 0.3 * j + rng.uniform(-0.03, 0.03))
                     for i in range(side) for j in range(side)])


def lattice_timing(sides=(10, 20, 30, 40), repeats=3, before_max=400):
    """A crowd of equality pair tasks: robots on a jittered square lattice, a pair task between
    each robot and its right and upper neighbours (level 1), a goal per robot (level 2), on the
    structured path with and without its sparse components (the latter only up to
    `before_max` robots). Median step and the largest difference of the two answers."""
    rng = np.random.default_rng(0)
    rows = []
    for side in sides:
        n = side * side
        q = _jittered_lattice(side, rng)
        times, answers, pairs = [], [], 0
        for mode in ("before", "now"):
            if mode == "before" and n > before_max:
                times.append(float("nan"))
                continue
            c = _two_level_controller(n, dense=mode == "before")
            pairs = 0
            for i in range(side):
                for j in range(side):
                    a = i * side + j
                    for b in ([a + 1] if j + 1 < side else []) + ([a + side] if i + 1 < side else []):
                        c.add_task(_core.PairAvoidance(a, b, 0.2, name=f"p{a}_{b}"), 1, gain=_core.Constant(1.0))
                        pairs += 1
            for a in range(n):
                c.add_task(_core.Goal(a, tuple(0.5 * q[a]), name=f"g{a}"), 2, gain=_core.Constant(1.0))
            c.step(0.0, q)
            per = []
            for k in range(repeats if mode == "before" else 7 * repeats):
                t0 = time.perf_counter()
                u = c.step(0.01 * (k + 1), q)
                per.append(time.perf_counter() - t0)
            if mode == "now":
                assert c.diagnostics.sparse_components == 1 and c.diagnostics.kkt_components == 1
            answers.append(np.asarray(u))
            times.append(float(np.median(per)))
        diff = float(np.abs(answers[0] - answers[1]).max()) if len(answers) == 2 else float("nan")
        rows.append((n, pairs, *times, diff))
    ns = np.array([r[0] for r in rows], float)
    y = np.array([r[3] for r in rows])
    return rows, float(np.polyfit(np.log(ns[-3:]), np.log(y[-3:]), 1)[0])


def deficient_timing(sizes=(50, 100, 200, 400, 800, 1600), sides=(10, 20, 30, 40), repeats=3, before_max=400):
    """Equality pair stacks over goals that the sparse components once left dense
    (docs/design.md#structure): the chain of chain_timing with one pair task duplicated (3-4
    twice), the chain on a line closed into a ring (pair 0-(N-1): the ring's rows sum to zero
    along the line), the lattice of lattice_timing with one pair task duplicated (these three
    rank-deficient), and the chain with goals on every other robot only (the goal level does
    not fix every robot: stacked on the chain). Median step with the default options (the
    structured path: its sparse component when it takes it) and with sparse_rows=0 (the
    coupled component factored densely, only up to `before_max` robots), the largest
    difference of the two answers, the level-1 rank (one row less than the pair tasks when
    rank-deficient) and whether the default step used a sparse component. Returns rows and
    the fitted exponents (last three sizes) per variant and column."""
    rng = np.random.default_rng(0)
    cases = [("chain, duplicated pair task", n, None) for n in sizes]
    cases += [("closed ring on a line", n, None) for n in sizes]
    cases += [("lattice, duplicated pair task", s * s, s) for s in sides]
    cases += [("chain, goals on every other robot", n, None) for n in sizes]
    rows = []
    for variant, n, side in tqdm(cases, desc="stacks once dense"):
        every = 2 if variant.endswith("every other robot") else 1
        dependent = 0 if every == 2 else 1
        if side is None:
            line = variant.startswith("closed")
            q = np.column_stack([np.arange(n) * 0.3, np.zeros(n) if line else rng.uniform(-0.1, 0.1, n)])
            pairs = [(i, i + 1) for i in range(n - 1)] + ([(0, n - 1)] if line else [(3, 4)] * dependent)
            goals = [(0.3 * i, 1.0) for i in range(n)]
        else:
            q = _jittered_lattice(side, rng)
            pairs = [(a, b) for a in range(n) for b in ([a + 1] if (a % side) + 1 < side else [])
                     + ([a + side] if a + side < n else [])] + [(0, 1)]
            goals = [tuple(0.5 * q[a]) for a in range(n)]
        times, answers, rank, sparse = [], [], -1, False
        for mode in ("default", "dense"):
            if mode == "dense" and n > before_max:
                times.append(float("nan"))
                continue
            c = _two_level_controller(n, dense=mode == "dense")
            for k, (a, b) in enumerate(pairs):
                c.add_task(_core.PairAvoidance(a, b, 0.2, name=f"p{k}"), 1, gain=_core.Constant(1.0))
            for a in range(0, n, every):
                c.add_task(_core.Goal(a, goals[a], name=f"g{a}"), 2, gain=_core.Constant(1.0))
            c.step(0.0, q)
            per = []
            reps = repeats if (mode == "dense" or c.diagnostics.sparse_components == 0) else 7 * repeats
            for k in range(reps):
                t0 = time.perf_counter()
                u = c.step(0.01 * (k + 1), q)
                per.append(time.perf_counter() - t0)
            if mode == "default":
                rank = c.diagnostics.levels[0].rank
                sparse = c.diagnostics.sparse_components > 0
            answers.append(np.asarray(u))
            times.append(float(np.median(per)))
        assert rank == len(pairs) - dependent, (variant, n, rank)
        diff = float(np.abs(answers[0] - answers[1]).max()) if len(answers) == 2 else float("nan")
        rows.append((variant, n, len(pairs), *times, diff, sparse))
    slopes = {}
    for variant in dict.fromkeys(r[0] for r in rows):
        sub = [r for r in rows if r[0] == variant]
        ns = np.log(np.array([r[1] for r in sub], float))
        out = []
        for col in (3, 4):
            y = np.array([r[col] for r in sub])
            ok = np.isfinite(y)
            out.append(float(np.polyfit(ns[ok][-3:], np.log(y[ok][-3:]), 1)[0]) if ok.sum() >= 2 else float("nan"))
        slopes[variant] = out
    return rows, slopes


def deficient_lines(rows, slopes):
    lines = ["", "## Rank-deficient equality pair stacks, and goals on some robots (median step, from Python)", "",
             "| stack | robots | pair tasks | default (structured path) [s] | sparse_rows=0 (dense component) [s] | "
             "max abs difference [m/s] | sparse component used |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {v} | {n} | {k} | {a:.5f} | {'—' if math.isnan(b) else f'{b:.4f}'} | "
              f"{'—' if math.isnan(d) else f'{d:.1e}'} | {'yes' if sp else 'no'} |" for v, n, k, a, b, d, sp in rows]
    lines.append("\nexponents (log-log fit over the last three sizes measured), default / sparse_rows=0: "
                 + "; ".join(f"{v} {a:.2f} / {b:.2f}" for v, (a, b) in slopes.items()))
    return lines


def set_vs_pairs(n, repeats=3):
    """crowd<n> with its pair avoidance as one PairAvoidanceSet (as bundled) and as one task per
    pair (the loader's expansion before, forced here by turning its set rule off): building the
    scenario (parse and validate, then the controller; median of `repeats`) and the run's
    contacts, clearance, arrival, largest command change and step time."""
    from teamstack.scenario import validate
    from teamstack.sim.simulate import build_controller

    rule = validate._one_pair_set
    out = {}
    try:
        for label, as_set in (("one set", True), ("a task per pair", False)):
            validate._one_pair_set = rule if as_set else (lambda *args: False)
            parse, build = [], []
            for _ in range(repeats):
                t0 = time.perf_counter()
                spec = ts.scenario.parse_scenario(crowd_text(n), name=f"crowd{n}")
                t1 = time.perf_counter()
                build_controller(spec)
                parse.append(t1 - t0)
                build.append(time.perf_counter() - t1)
            r = ts.simulate(spec)
            goals = np.array([tk.params["target"] for tk in spec.tasks if tk.kind == "goal"])
            m = crowd_metrics(r.t, r.q, r.pose[:, :, :2], goals, r.qdot, spec.robots[0].radius)
            out[label] = (len(spec.tasks), float(np.median(parse)), float(np.median(build)), m,
                          float(np.median(r.step_wall_time)))
    finally:
        validate._one_pair_set = rule
    return out


def figure(runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 5))
    axes = np.atleast_1d(axes)
    for ax, (title, (_t, xy)) in zip(axes, runs.items()):
        for i in range(xy.shape[1]):
            ax.plot(xy[:, i, 0], xy[:, i, 1], lw=0.8)
            ax.plot(*xy[0, i], "o", ms=3, color="k")
        ax.set_aspect("equal")
        ax.set_title(title)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="also N = 64")
    ap.add_argument("--sizes", type=int, nargs="*", help="crowd sizes (default 8 16 32, with --full 64)")
    ap.add_argument("--save", action="store_true", help="write the report and figures to bench/results/")
    ap.add_argument("--rps-max-n", type=int, default=64, help="run rps only on crowds up to this size")
    ap.add_argument("--chain-sizes", type=int, nargs="*", default=[50, 100, 200, 400, 800, 1600],
                    help="robots of the pair-task chain (the dense 'before' column only up to 400)")
    ap.add_argument("--set-sizes", type=int, nargs="*", default=[8, 16, 32, 64],
                    help="crowds run with their pair avoidance as one set and as one task per pair")
    ap.add_argument("--only-chain", action="store_true", help="only the set-versus-pairs and chain tables")
    ap.add_argument("--lattice-sides", type=int, nargs="*", default=[10, 20, 30, 40],
                    help="sides of the rank-deficient lattice (robots: side²)")
    ap.add_argument("--only-deficient", action="store_true",
                    help="only the rank-deficient chain, ring and lattice table")
    ap.add_argument("--steps-only", action="store_true",
                    help="only the controller step-timing table (N = 100 and 1000, ring and dense disc)")
    ap.add_argument("--only-least-violation", action="store_true",
                    help="only the N = 100 ring start with the least-violation step off and on")
    ap.add_argument("--jam", type=int, metavar="N",
                    help="only the N-robot crowd run through its jam: per-window step times, the slowest steps "
                         "with their reasons (with --save, a figure)")
    ap.add_argument("--jam-steps", type=int,
                    help="steps of the --jam run (default: about 22 ring radii from the ring, 300 from the disc)")
    ap.add_argument("--jam-start", choices=("ring", "disc"), default="ring",
                    help="the --jam run's start: the bundled ring (one jam in the middle) or the dense disc "
                         "(a jam that lasts)")
    args = ap.parse_args()
    if args.only_least_violation:
        print("\n".join(machine_info() + [f"load average at start: {os.getloadavg()[0]:.1f}", ""]
                        + least_violation_table() + ["", f"load average at end: {os.getloadavg()[0]:.1f}"]))
        return
    if args.jam:
        print("\n".join(machine_info() + [f"load average at start: {os.getloadavg()[0]:.1f}", ""]
                        + jam_table(args.jam, args.jam_steps, start=args.jam_start, save=args.save)))
        return
    if args.only_deficient:
        print("\n".join(machine_info() + [f"load average at start: {os.getloadavg()[0]:.1f}"]
                        + deficient_lines(*deficient_timing(args.chain_sizes, args.lattice_sides))
                        + [f"load average at end: {os.getloadavg()[0]:.1f}"]))
        return
    if args.steps_only:
        print("\n".join(machine_info() + [f"load average at start: {os.getloadavg()[0]:.1f}", ""] + step_table()))
        return
    sizes = args.sizes or ([8, 16, 32, 64] if args.full else [8, 16, 32])
    lines = machine_info() + [f"load average at start: {os.getloadavg()[0]:.1f}"]
    if not args.only_chain:
        lines += ["", "## Antipodal crowd (Create 2, footprint r + b = 0.2695 m, 30 Hz)", "",
                                  "| method | N | contacts | min body clearance [m] | robots arrived | arrival [s] | "
                                  "largest Δcommand [m/s] | at Δt/2 [m/s] | wheel saturations | step median [ms] | "
                                  "step max [ms] |",
                                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        try:
            import rps  # noqa: F401
            have_rps = True
        except ImportError as exc:
            have_rps = False
            lines.insert(0, f"rps not importable: {exc}")
        jobs = [(n, m) for n in sizes
                for m in ("teamstack", "teamstack 0.2 m/s") + (("rps",) if have_rps and n <= args.rps_max_n else ())]
        for n, method in tqdm(jobs, desc="crowd runs"):
            half = ""
            if method == "teamstack":
                (c, clr, arr, dv, narr), steps, sat, traj = run_teamstack(n)
                half = f"{run_teamstack(n, control_period=0.0165)[0][3]:.4f}"
            elif method == "teamstack 0.2 m/s":
                (c, clr, arr, dv, narr), steps, sat, traj = run_teamstack(n, max_speed=0.2)
            else:
                (c, clr, arr, dv, narr), steps, sat, traj = run_rps(n)
            if args.save:
                slug = method.replace(" ", "_").replace("/", "")
                figure({f"{method}, N = {n}": traj}, OUT / "crowd" / f"crowd{n}_{slug}.png")
            arr_s = f"{arr:.1f}" if arr is not None else "not all"
            lines.append(f"| {method} | {n} | {c} | {clr:.3f} | {narr}/{n} | {arr_s} | {dv:.4f} | {half} | {sat} | "
                         f"{np.median(steps) * 1e3:.3f} | {np.max(steps) * 1e3:.3f} |")
        lines += [""] + step_table()
        if have_rps:
            med, mx = rps_step_timing(100, 30)
            lines.append(f"\nrps `create_single_integrator_barrier_certificate` on the N = 100 ring start (30 steps): "
                         f"median {med * 1e3:.1f} ms, max {mx * 1e3:.1f} ms. N = 1000 is not run: its QP is dense "
                         "over all N(N-1)/2 pairs (a 499500 x 2000 constraint matrix, 8 GB).")
    lines += ["", "## The crowds with pair avoidance as one set and as one task per pair", "",
              "| N | pair avoidance as | tasks | parse + validate [s] | controller built [s] | contacts | "
              "min body clearance [m] | arrived | arrival [s] | largest Δcommand [m/s] | step median [ms] |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in tqdm(args.set_sizes, desc="set vs pairs"):
        for label, (k, p, b, (c, clr, arr, dv, narr), step) in set_vs_pairs(n).items():
            arr_s = f"{arr:.2f}" if arr is not None else "not all"
            lines.append(f"| {n} | {label} | {k} | {p:.3f} | {b:.3f} | {c} | {clr:.5f} | {narr}/{n} | {arr_s} | "
                         f"{dv:.4f} | {step * 1e3:.3f} |")
    rows, slopes = chain_timing(args.chain_sizes)
    lines += ["", "## Chain of pair tasks over goals (median step, from Python)", "",
              "| robots | equality pair tasks, structured path, dense component (before) [s] | "
              "equality pair tasks, sparse component (now) [s] | max abs difference [m/s] | "
              "barrier pair tasks + speed limit, block QP [s] |",
              "|---|---|---|---|---|"]
    lines += [f"| {n} | {'—' if math.isnan(a) else f'{a:.4f}'} | {b:.5f} | "
              f"{'—' if math.isnan(d) else f'{d:.1e}'} | {c:.5f} |" for n, a, b, c, d in rows]
    lines.append(f"\nexponent (log-log fit over the last three sizes measured): equality before {slopes[0]:.2f}, "
                 f"equality now {slopes[1]:.2f}, barrier {slopes[2]:.2f}")
    rows, slope = lattice_timing()
    lines += ["", "## A crowd of equality pair tasks (jittered lattice, neighbour pairs) over goals "
              "(median step, from Python)", "",
              "| robots | pair tasks | dense component (before) [s] | sparse component (now) [s] | "
              "max abs difference [m/s] |", "|---|---|---|---|---|"]
    lines += [f"| {n} | {k} | {'—' if math.isnan(a) else f'{a:.4f}'} | {b:.5f} | "
              f"{'—' if math.isnan(d) else f'{d:.1e}'} |" for n, k, a, b, d in rows]
    lines.append(f"\nexponent of the sparse column (log-log fit over the last three sizes): {slope:.2f}")
    lines += deficient_lines(*deficient_timing(args.chain_sizes, args.lattice_sides))
    report = "\n".join(lines) + "\n"
    print(report)
    if args.save:
        save_report(report, OUT / "crowd.txt")


if __name__ == "__main__":
    main()
