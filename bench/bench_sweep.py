"""Wall time of a sweep: the bundled Monte Carlo study of Experiment 1 run by a
serial loop in this process against the embedded Dask local cluster.

    python bench/bench_sweep.py [--runs 1000] [--workers 2] [--rounds 1] [--save]

Each round runs the study once serially (``teamstack.sweep(..., serial=True)``)
and once as ``teamstack sweep`` does by default (``teamstack.sweep(...,
workers=N)``: it starts its local cluster of N processes of one thread each,
runs the study and stops the cluster, all inside the timed call). Rounds
alternate which of the two goes first, so that load from other processes on
the machine affects both alike. The speed-up is serial wall time over the
cluster's wall time, start and stop included; the cluster's start (in a thread,
while the runs are drawn), how long the sweep still waited for it, its stop (in
a thread, while the part files are merged) and how long the sweep waited for
that are given too. The load average is printed before each measurement, since the
numbers only mean something next to each other on the same machine at the same
time. CPU times per run compare on a loaded machine too: each run's own CPU
time (``cpu_time_s``, the thread that runs it: the same code in the serial loop
and on a worker), the worker processes' total CPU time (their imports and Dask's
own work included) and this process's during the cluster sweep (the client, the
scheduler, the nannies, the part files). The two result tables are compared
(every column except the timing ones must be identical).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine_info, save_report  # noqa: E402


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f}/{five:.2f}/{fifteen:.2f}"


def _round(study: Any, r: int, n: int, workers: int) -> Dict[str, Any]:
    """One round: the serial loop and the local cluster, in the order of the round's parity."""
    import pyarrow.parquet as pq

    from teamstack.sweep import sweep
    from teamstack.sweep.metrics import TIMING_COLUMNS

    measured: Dict[str, Any] = {"order": ["serial", "cluster"] if r % 2 == 0 else ["cluster", "serial"]}
    tables = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        for kind in measured["order"]:
            load = _load()
            out = Path(tmp) / kind
            c0 = time.process_time()
            t0 = time.perf_counter()
            if kind == "serial":
                outcome = sweep(study, out, serial=True, progress=False)
            else:
                outcome = sweep(study, out, workers=workers, progress=False)
            wall = time.perf_counter() - t0
            cpu = time.process_time() - c0
            table = pq.read_table(out / "runs.parquet")
            run_cpu = table.column("cpu_time_s").to_pylist()
            run_wall = table.column("wall_time_s").to_pylist()
            tables[kind] = table
            measured[kind] = dict(load=load, wall=wall, cpu=cpu, timings=outcome.timings,
                                  worker_cpu=outcome.worker_cpu_time, worker_start=outcome.worker_start,
                                  run_cpu=sum(run_cpu) / n, run_cpu_median=statistics.median(run_cpu),
                                  run_wall_median=statistics.median(run_wall))
    a, b = tables["serial"], tables["cluster"]
    keep = [c for c in a.column_names if c not in TIMING_COLUMNS]
    measured["identical"] = a.column_names == b.column_names and a.select(keep).equals(b.select(keep))
    return measured


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--save", action="store_true", help="write bench/results/sweep.md")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "sweep.md")
    ap.add_argument("--one-round", type=int, help=argparse.SUPPRESS)  # internal: one round, printed as JSON
    args = ap.parse_args()

    from teamstack.sweep.spec import load_study

    study = load_study("exp1_montecarlo")
    study = dataclasses.replace(study, sweep=study.sweep.model_copy(update={"runs": args.runs}))
    lines = machine_info()
    try:
        import dask
        import distributed
        lines.append(f"dask: {dask.__version__}, distributed: {distributed.__version__}")
    except ImportError:  # pragma: no cover
        pass
    lines += [f"study: exp1_montecarlo, {args.runs} runs, {args.workers} workers, {args.rounds} round(s)", ""]
    n = args.runs
    if args.one_round is not None:  # one round in this (fresh) process: its measurements as JSON
        print(json.dumps(_round(study, args.one_round, n, args.workers)))
        return 0
    print("\n".join(lines))
    rows = []
    identical = True
    for r in range(args.rounds):
        # each round in a fresh process, as 'teamstack sweep' runs: no thread of an earlier cluster
        # is left, so the cluster forks its workers (docs/sweeps.md)
        proc = subprocess.run([sys.executable, __file__, "--runs", str(n), "--workers", str(args.workers),
                               "--one-round", str(r)], capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 2
        measured = json.loads(proc.stdout.strip().splitlines()[-1])
        for kind in measured["order"]:
            m = measured[kind]
            tm = m.get("timings", {})
            extra = ""
            if kind == "cluster":
                extra = (f" (workers started by {m['worker_start']}; cluster start {tm.get('cluster_start', 0):.2f} s, "
                         f"waited for {tm.get('cluster_wait', 0):.2f} s, stop {tm.get('cluster_stop', 0):.2f} s, "
                         f"waited for {tm.get('cluster_stop_wait', 0):.2f} s)")
            print(f"round {r}: {kind} {m['wall']:.2f} s{extra}, load {m['load']}", flush=True)
        identical = identical and measured["identical"]
        rows.append(measured)

    out_lines = ["", "| round | load (1/5/15 min) serial / cluster | serial loop | per run | local cluster, "
                 "start and stop included | per run | speed-up | sweep without the wait for the start and the "
                 "stop | CPU per run: serial loop's runs / serial process / workers' runs / worker processes / "
                 "this process (cluster) |",
                 "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r, m in enumerate(rows):
        s, c = m["serial"], m["cluster"]
        tm = c["timings"]
        inner = c["wall"] - tm.get("cluster_wait", 0.0) - tm.get("cluster_stop_wait", 0.0)
        wcpu = c["worker_cpu"]
        out_lines.append(
            f"| {r} | {s['load']} / {c['load']} | {s['wall']:.2f} s | {1e3 * s['wall'] / n:.2f} ms | "
            f"{c['wall']:.2f} s ({c['worker_start']}; start {tm.get('cluster_start', 0):.2f} s, "
            f"waited {tm.get('cluster_wait', 0):.2f} s, "
            f"stop {tm.get('cluster_stop', 0):.2f} s, waited {tm.get('cluster_stop_wait', 0):.2f} s) | "
            f"{1e3 * c['wall'] / n:.2f} ms | "
            f"{s['wall'] / c['wall']:.2f}x | {inner:.2f} s ({s['wall'] / inner:.2f}x) | "
            f"{1e3 * s['run_cpu']:.2f} / {1e3 * s['cpu'] / n:.2f} / {1e3 * c['run_cpu']:.2f} / "
            f"{'-' if wcpu is None else f'{1e3 * wcpu / n:.2f}'} / {1e3 * c['cpu'] / n:.2f} ms |")
    last = rows[-1]
    out_lines += ["", f"median CPU time of one run: serial loop {1e3 * last['serial']['run_cpu_median']:.2f} ms, "
                  f"workers {1e3 * last['cluster']['run_cpu_median']:.2f} ms; median wall time of one run in the "
                  f"serial loop {1e3 * last['serial']['run_wall_median']:.2f} ms",
                  f"results of the serial loop and the cluster identical (all columns but the timing ones): "
                  f"{'yes' if identical else 'NO'}"]
    print("\n".join(out_lines))
    if args.save:
        save_report("\n".join(lines + out_lines) + "\n", args.out)
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
