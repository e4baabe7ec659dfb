"""Figure output of a run: the v0.1 figure code against today's, in one process.

    python bench/bench_figures.py [--scenarios exp1 fig2] [--repeats N] [--save]

For each scenario (and its variants) the result is simulated once, then the
figures that ``teamstack run`` writes are drawn into temporary directories,
interleaved, ``--repeats`` times each:

- ``v0.1``: the figure module of commit BASELINE (read with ``git show`` from
  this repository), as ``teamstack run`` called it: PNG and PDF, one figure
  after the other in this process;
- ``today``: ``teamstack.viz.plots`` as ``teamstack run`` calls it now (PNG at
  110 dpi, drawn by one worker process per idle CPU);
- ``today png,pdf``: the same with ``--formats png,pdf``;
- ``today png, 1 process`` / ``2 processes``: PNG with that many processes.

The table gives the median wall time and the median CPU time (this process
and its worker processes) over the repeats, and the ratios of the v0.1
medians to each. On a shared machine the rows are interleaved so that load
affects them alike; when other work keeps every CPU busy the parallel
workers cannot shorten the wall time, and the CPU ratio is the one that
tells what the code saves.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import types
from typing import Dict, List
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, save_report  # noqa: E402

BASELINE = "c1274d9"  # v0.1 with the package layout of today
ROOT = Path(__file__).resolve().parents[1]


def baseline_module() -> types.ModuleType:
    """The v0.1 ``teamstack.viz.plots`` as a module ``teamstack.viz._plots_v01``."""
    try:
        source = subprocess.run(["git", "-C", str(ROOT), "show", f"{BASELINE}:src/teamstack/viz/plots.py"],
                                check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        sys.exit(f"bench_figures: cannot read the v0.1 figure code from git ({exc}); "
                 "run from a clone with its history")
    name = "teamstack.viz._plots_v01"
    spec = importlib.util.spec_from_loader(name, loader=None)
    assert spec is not None
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "teamstack.viz"
    sys.modules[name] = mod
    exec(compile(source, f"{BASELINE}:src/teamstack/viz/plots.py", "exec"), mod.__dict__)
    return mod


def runs_of(name: str):
    import teamstack as ts
    from teamstack.sim.variants import select_runs

    scenario = ts.load_scenario(name)
    return {key: ts.simulate(sc) for key, sc in select_runs(scenario, None)}


def write_all(plots, results, out: Path, **kw) -> int:
    """What ``teamstack run`` writes: each run's figures, then the comparison."""
    n = 0
    for key, r in results.items():
        n += len(plots.plot_result(r, out / key, **kw))
    if len(results) > 1:
        n += len(plots.plot_comparison(results, out / "compare", **kw))
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["exp1", "fig2"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--save", action="store_true", help="write bench/results/figures.md")
    args = ap.parse_args()

    import matplotlib  # noqa: F401  (imported once, outside the timings)
    from teamstack.viz import plots

    old = baseline_module()
    methods = {
        "v0.1 (png+pdf, serial)": lambda res, out: write_all(old, res, out, formats=("png", "pdf")),
        "today (png, default jobs)": lambda res, out: write_all(plots, res, out),
        "today png,pdf (default jobs)": lambda res, out: write_all(plots, res, out, formats=("png", "pdf")),
        "today png, 1 process": lambda res, out: write_all(plots, res, out, jobs=1),
        "today png, 2 processes": lambda res, out: write_all(plots, res, out, jobs=2),
    }
    try:
        load = " (load average %.2f %.2f %.2f)" % os.getloadavg()
    except OSError:
        load = ""
    lines = machine_info() + [f"worker processes: {plots.default_jobs()}{load}", ""]
    for scen in args.scenarios:
        results = runs_of(scen)
        times: Dict[str, List[float]] = {m: [] for m in methods}
        cpus: Dict[str, List[float]] = {m: [] for m in methods}
        counts = {}
        tmp = Path(tempfile.mkdtemp(prefix="bench_figures_"))
        try:
            for rep in range(args.repeats):
                for m, fn in methods.items():
                    out = tmp / f"{rep}-{len(times[m])}-{abs(hash(m))}"
                    c0, start = os.times(), time.perf_counter()
                    counts[m] = fn(results, out)
                    times[m].append(time.perf_counter() - start)
                    c1 = os.times()
                    cpus[m].append(sum(c1[:4]) - sum(c0[:4]))
                    shutil.rmtree(out, ignore_errors=True)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        first = next(iter(methods))
        ref, ref_cpu = statistics.median(times[first]), statistics.median(cpus[first])
        lines.append(f"## {scen}: {len(results)} run(s), {args.repeats} repeats")
        lines.append("| method | files | wall [s] | v0.1 / this (wall) | CPU [s] | v0.1 / this (CPU) |")
        lines.append("|---|---:|---:|---:|---:|---:|")
        for m in methods:
            med, cpu = statistics.median(times[m]), statistics.median(cpus[m])
            lines.append(f"| {m} | {counts[m]} | {med:.2f} | {ref / med:.2f} | {cpu:.2f} | {ref_cpu / cpu:.2f} |")
        lines.append("")
        print("\n".join(lines[-(len(methods) + 4):]), flush=True)
    report = "\n".join(lines)
    if args.save:
        save_report(report, ROOT / "bench" / "results" / "figures.md")


if __name__ == "__main__":
    main()
