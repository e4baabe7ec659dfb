"""Before/after comparison of two source trees of teamstack on the benchmarks they share.

    python bench/compare_versions.py --old /path/to/old/tree [--new .] [--rounds 7] [--save] [--out PATH]

Each tree must have its core built and importable with ``PYTHONPATH=<tree>/src``
(``scripts/dev-build.sh`` here; an older tree built with CMake into its own
build directory and its ``_core*.so`` linked into ``src/teamstack``), and its
benchmark helpers as the tree's own bench scripts expect (``teamstack_bench``
under ``build/*/bench`` for this tree: ``BENCH=1 bash scripts/dev-build.sh``).
Nothing is installed.

Every benchmark script that exists in both trees is run by each tree's own copy,
as a separate process, on the same problem (same arguments and seed), in
interleaved order: in round k the two trees run one after the other, the old
one first in even rounds and the new one first in odd rounds. A last item runs
``teamstack.simulate`` on the old tree's bundled scenarios (the new tree reads
the same files, with ``between: centres`` added to avoidance tasks, the old
format's only meaning: the new format's default is body to body), and checks
that both trees compute the same trajectories.

Every median time in the scripts' markdown tables (columns or cells with a
time unit, p90 columns left out) is collected per round. The report gives, per
table cell, the median over rounds of each tree, the ratio new / old of those
medians and the range of the per-round ratios (each round's new run against the
old run beside it), then per item the wall time, the CPU time of the process
and the 1-minute load average at its start: on a shared machine, CPU / wall
well below 1 means the run waited for a core.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, save_report  # noqa: E402

HERE = Path(__file__).resolve().parent
UNITS = {"ns": 1e-9, "µs": 1e-6, "us": 1e-6, "ms": 1e-3, "s": 1.0}
TIME_IN_CELL = re.compile(r"(\d+(?:\.\d+)?(?:e[+-]?\d+)?)\s*(ns|µs|us|ms|s)(?![\w])")
NUMBER = re.compile(r"^-?\d+(?:\.\d+)?(?:e[+-]?\d+)?$")
# Names the two trees give the same thing (the C++ timing loop moved out of the module).
ALIASES = [("(`_bench_step`)", "(C++ loop)"), ("(`teamstack_bench.step_loop`)", "(C++ loop)")]
# The peer row that normalises teamstack's rows, per item (see normalised()).
REFERENCES = {"bench_solver.py": "DAQP Model (default tol)", "bench_solver.py --damped": "DAQP Model (default tol)",
              "bench_scale.py --quick": "DAQP hierarchical (Model update + solve)"}
TEAMSTACK_ROWS = ("teamstack", "default", "path=", "split_groups")
SCENARIOS = ("exp1", "exp2", "fig1", "fig2")
SIM_REPEATS = 5


@dataclass
class Item:
    name: str
    script: Optional[str]  # a bench script both trees have, or None: the simulate item of this file
    args: List[str] = field(default_factory=list)


ITEMS = [
    Item("bench_solver.py", "bench_solver.py"),
    Item("bench_solver.py --damped", "bench_solver.py", ["--damped"]),
    Item("bench_controller.py", "bench_controller.py"),
    Item("bench_scale.py --quick", "bench_scale.py", ["--quick"]),
    Item("simulate (bundled scenarios of the old tree)", None),
]


@dataclass
class Run:
    wall: float
    cpu: float
    load: float
    cells: Dict[Tuple[str, ...], float]


# --------------------------------------------------------------------------
# the simulate item (child mode: runs inside the tree under test)
# --------------------------------------------------------------------------


def _with_centres(text: str) -> str:
    """The old format's avoidance distances are centre to centre: say so for the new format."""
    out = []
    for line in text.splitlines():
        out.append(line)
        m = re.match(r"^(\s*)kind:\s*(obstacle|pair_avoidance)\s*$", line)
        if m:
            out.append(f"{m.group(1)}between: centres")
    return "\n".join(out) + "\n"


def simulate_child(old_tree: Path, convert: bool, dump: Path) -> None:
    import numpy as np

    t0 = time.perf_counter()
    import teamstack

    t_import = time.perf_counter() - t0
    lines = [f"teamstack {teamstack.__version__} from {Path(teamstack.__file__).parent}", "",
             "| what | s |", "|---|---:|", f"| import teamstack (numpy already imported) | {t_import:.4f} s |", "",
             "| scenario | load + simulate s | simulate s |", "|---|---:|---:|"]
    arrays: Dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            src = old_tree / "src/teamstack/scenarios" / f"{name}.yaml"
            path = src
            if convert:
                path = Path(tmp) / src.name
                path.write_text(_with_centres(src.read_text()))
            both: List[float] = []
            sim: List[float] = []
            for _ in range(SIM_REPEATS):
                t0 = time.perf_counter()
                sc = teamstack.load_scenario(path)
                t1 = time.perf_counter()
                res = teamstack.simulate(sc)
                t2 = time.perf_counter()
                both.append(t2 - t0)
                sim.append(t2 - t1)
            lines.append(f"| {name} | {statistics.median(both):.4f} s | {statistics.median(sim):.4f} s |")
            for key in ("t", "q", "qdot"):
                arrays[f"{name}.{key}"] = np.asarray(getattr(res, key))
    np.savez(dump, **arrays)  # type: ignore[arg-type]
    print("\n".join(lines))


# --------------------------------------------------------------------------
# running and parsing
# --------------------------------------------------------------------------


def _unit_of(header: str) -> Optional[str]:
    for tok in re.split(r"[\s()]+", header):
        if tok in UNITS:
            return tok
    return None


def parse_tables(text: str) -> Dict[Tuple[str, ...], float]:
    """{(section, first column's header, row label, column header): seconds} for every
    median time of the markdown tables in ``text``."""
    cells: Dict[Tuple[str, ...], float] = {}
    section = ""
    header: Optional[List[str]] = None
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("#"):
            section = line.lstrip("#").strip()
            header = None
            continue
        if not line.startswith("|"):
            header = None
            continue
        row = [c.strip() for c in line.strip("|").split("|")]
        if header is None:
            header = row
            continue
        if all(set(c) <= set("-:") for c in row):
            continue
        label = row[0]
        for a, b in ALIASES:
            label = label.replace(a, b)
        for col, cell in zip(header[1:], row[1:]):
            if "p90" in col:
                continue
            unit = _unit_of(col)
            value: Optional[float] = None
            if unit is not None and NUMBER.match(cell):
                value = float(cell) * UNITS[unit]
            else:
                m = TIME_IN_CELL.search(cell)
                if m:
                    value = float(m.group(1)) * UNITS[m.group(2)]
            if value is not None:
                cells[(section, header[0], label, col)] = value
    return cells


def run_item(item: Item, tree: Path, old_tree: Path, is_new: bool, dump: Path) -> Run:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    if item.script is None:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child-simulate", str(old_tree),
               "--dump", str(dump)] + (["--convert"] if is_new else [])
    else:
        cmd = [sys.executable, str(tree / "bench" / item.script)] + item.args
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=str(tree), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (PYTHONPATH={env['PYTHONPATH']}) failed:\n{proc.stdout}\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Run(wall, cpu, load, parse_tables(proc.stdout))


def _fmt_time(s: float) -> str:
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} µs"
    if s < 1.0:
        return f"{s * 1e3:.3f} ms"
    return f"{s:.3f} s"


def trajectories_match(old: Path, new: Path) -> List[str]:
    import numpy as np

    a, b = np.load(old), np.load(new)
    out = []
    for name in SCENARIOS:
        if a[f"{name}.t"].shape != b[f"{name}.t"].shape:
            out.append(f"- {name}: different time grids {a[f'{name}.t'].shape} and {b[f'{name}.t'].shape}")
            continue
        dq = float(np.max(np.abs(a[f"{name}.q"] - b[f"{name}.q"])))
        dv = float(np.max(np.abs(a[f"{name}.qdot"] - b[f"{name}.qdot"])))
        out.append(f"- {name}: {a[f'{name}.t'].size} samples, max |Δq| = {dq:.1e} m, max |Δq̇| = {dv:.1e} m/s")
    return out


def normalised(item: Item, o: List[Run], n: List[Run]) -> List[str]:
    """teamstack's rows divided by a peer's row of the same table in the same run (the peer is the
    same code in both trees, so the quotient cancels the machine's speed of the moment): new / old."""
    if item.name not in REFERENCES:
        return []
    ref_label = REFERENCES[item.name]
    lines = [f"Relative to `{ref_label}` of the same table and run (the same code in both trees): "
             "median over rounds of each run's quotient; new / old < 1: teamstack gained on the peer.", "",
             "| section | row | column | old ÷ peer | new ÷ peer | new / old |", "|---|---|---|---:|---:|---:|"]
    for k in o[0].cells:
        ref = (k[0], k[1], ref_label, k[3])
        if k[2] == ref_label or not k[2].startswith(TEAMSTACK_ROWS):
            continue
        if not all(k in r.cells and ref in r.cells and r.cells[ref] > 0 for r in o + n):
            continue
        qo = statistics.median(r.cells[k] / r.cells[ref] for r in o)
        qn = statistics.median(r.cells[k] / r.cells[ref] for r in n)
        lines.append(f"| {k[0]} | {k[2]} | {k[3]} | {qo:.3g} | {qn:.3g} | {qn / qo:.2f} |")
    return lines + [""]


def report(old_tree: Path, new_tree: Path, rounds: int, runs: Dict[str, Dict[str, List[Run]]],
           sim_check: Sequence[str], command: str) -> str:
    lines = ["# Before and after: " + f"{old_tree} (old) against {new_tree} (new)", ""]
    lines += [f"- {x}" for x in machine_info()]
    lines += [f"- command: `{command}`",
              f"- {rounds} rounds; in each, the two trees run every item one after the other (old first in even "
              "rounds, new first in odd ones), each with its own bench script, as a separate process", ""]
    lines += ["## Items: wall and CPU time per run, load average at start", "",
              "| item | old wall s | new wall s | old CPU s | new CPU s | CPU / wall (old, new) | load (min–max) |",
              "|---|---:|---:|---:|---:|---|---|"]
    for item in ITEMS:
        o, n = runs[item.name]["old"], runs[item.name]["new"]
        mw = [statistics.median(r.wall for r in v) for v in (o, n)]
        mc = [statistics.median(r.cpu for r in v) for v in (o, n)]
        loads = [r.load for r in o + n]
        lines.append(f"| {item.name} | {mw[0]:.2f} | {mw[1]:.2f} | {mc[0]:.2f} | {mc[1]:.2f} | "
                     f"{mc[0] / mw[0]:.2f}, {mc[1] / mw[1]:.2f} | {min(loads):.2f}–{max(loads):.2f} |")
    lines += ["", "## Median times, new / old", "",
              "Median over rounds of each table cell; ratio = new median / old median (< 1: faster after); "
              "per-round: range of new / old within each round.", ""]
    for item in ITEMS:
        o, n = runs[item.name]["old"], runs[item.name]["new"]
        keys = [k for k in o[0].cells if all(k in r.cells for r in o + n)]
        missing = sorted({k for r in o + n for k in r.cells} - set(keys))
        lines += [f"### {item.name}", "", "| section | row | column | old | new | new / old | per-round new / old |",
                  "|---|---|---|---:|---:|---:|---|"]
        for k in keys:
            ov = statistics.median(r.cells[k] for r in o)
            nv = statistics.median(r.cells[k] for r in n)
            paired = [b.cells[k] / a.cells[k] for a, b in zip(o, n) if a.cells[k] > 0]
            ratio = f"{nv / ov:.2f}" if ov > 0 else "—"
            rng = f"{min(paired):.2f}–{max(paired):.2f}" if paired else "—"
            lines.append(f"| {k[0]} | {k[2]} | {k[3]} | {_fmt_time(ov)} | {_fmt_time(nv)} | {ratio} | {rng} |")
        if missing:
            lines += ["", f"- cells in one tree or one round only (not compared): {len(missing)}"]
        lines.append("")
        lines += normalised(item, o, n)
    lines += ["## Same trajectories", "",
              "`simulate` of the old tree's bundled scenarios, old against new (same files, avoidance centre to "
              "centre):", ""] + list(sim_check)
    return "\n".join(lines) + "\n"


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old", type=Path, help="the old source tree (its core built, importable from <tree>/src)")
    ap.add_argument("--new", type=Path, default=HERE.parent, help="the new source tree (default: this one)")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7)")
    ap.add_argument("--only", action="append", default=None, help="run only the items whose name starts so")
    ap.add_argument("--save", action="store_true", help="write the report to bench/results/before_after.md")
    ap.add_argument("--out", type=Path, default=None, help="with --save: write here instead")
    ap.add_argument("--child-simulate", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--convert", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--dump", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child_simulate is not None:
        simulate_child(args.child_simulate, args.convert, args.dump)
        return 0
    if args.old is None:
        ap.error("--old is required")
    old_tree, new_tree = args.old.resolve(), args.new.resolve()
    global ITEMS
    if args.only:
        ITEMS = [i for i in ITEMS if any(i.name.startswith(p) for p in args.only)]
    runs: Dict[str, Dict[str, List[Run]]] = {i.name: {"old": [], "new": []} for i in ITEMS}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        dumps = {"old": Path(tmp) / "old.npz", "new": Path(tmp) / "new.npz"}
        for k in range(args.rounds):
            order = ["old", "new"] if k % 2 == 0 else ["new", "old"]
            for item in ITEMS:
                for which in order:
                    tree = old_tree if which == "old" else new_tree
                    r = run_item(item, tree, old_tree, which == "new", dumps[which])
                    runs[item.name][which].append(r)
                    print(f"[{time.perf_counter() - t_start:7.1f} s] round {k + 1}/{args.rounds} {item.name} "
                          f"{which}: wall {r.wall:.2f} s, CPU {r.cpu:.2f} s, load {r.load:.2f}", file=sys.stderr)
        sim_check = trajectories_match(dumps["old"], dumps["new"]) if dumps["old"].exists() else []
    command = "python bench/compare_versions.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = report(old_tree, new_tree, args.rounds, runs, sim_check, command)
    print(text)
    if args.save:
        save_report(text, args.out or HERE / "results" / "before_after.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
