"""Wall time of a sweep: the bundled Monte Carlo study of Experiment 1 run by a
serial loop in this process against the embedded Dask local cluster.

    python bench/bench_sweep.py [--runs 1000] [--workers 2] [--rounds 1] [--save]

Each round runs the study once serially (``teamstack.sweep(..., serial=True)``)
and once on a local cluster (processes, one thread each); rounds alternate the
two so that load from other processes on the machine affects both alike. The
cluster's start-up is timed apart from the sweep itself, and both speed-ups
are given (with and without it). The load average is printed before each
measurement, since the numbers only mean something next to each other on the
same machine at the same time, and the CPU time per run of the serial loop, of
the workers (summed) and of this process while the cluster runs (client,
scheduler, part files): on a loaded machine the CPU times still compare. The two result tables are compared (every
column except the wall-time ones must be identical).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine_info, save_report  # noqa: E402


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f}/{five:.2f}/{fifteen:.2f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--save", action="store_true", help="write bench/results/sweep.md")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "sweep.md")
    args = ap.parse_args()

    import distributed

    import teamstack as ts
    from teamstack.sweep.metrics import TIMING_COLUMNS
    from teamstack.sweep.run import local_cluster
    from teamstack.sweep.spec import load_study

    study = load_study("exp1_montecarlo")
    study = dataclasses.replace(study, sweep=study.sweep.model_copy(update={"runs": args.runs}))
    lines = machine_info()
    try:
        import dask
        lines.append(f"dask: {dask.__version__}, distributed: {distributed.__version__}")
    except ImportError:  # pragma: no cover
        pass
    lines += [f"study: exp1_montecarlo, {args.runs} runs, {args.workers} workers, {args.rounds} round(s)", ""]
    print("\n".join(lines))
    rows = []
    tables = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        for r in range(args.rounds):
            load = _load()
            t0 = time.perf_counter()
            c0 = time.process_time()
            ts.sweep(study, Path(tmp) / f"serial{r}", serial=True, progress=False)
            serial = time.perf_counter() - t0
            serial_cpu = time.process_time() - c0
            tables["serial"] = Path(tmp) / f"serial{r}"

            load2 = _load()
            t0 = time.perf_counter()
            cluster = local_cluster(args.workers)  # the cluster 'teamstack sweep' starts
            client = distributed.Client(cluster)
            startup = time.perf_counter() - t0
            cpu0 = sum(client.run(time.process_time).values())
            m0 = time.process_time()
            t1 = time.perf_counter()
            ts.sweep(study, Path(tmp) / f"dask{r}", client=client, progress=False)
            work = time.perf_counter() - t1
            main_cpu = time.process_time() - m0  # this process: the client, the scheduler, part files
            worker_cpu = sum(client.run(time.process_time).values()) - cpu0
            t2 = time.perf_counter()
            client.close()
            cluster.close()
            shutdown = time.perf_counter() - t2
            tables["dask"] = Path(tmp) / f"dask{r}"
            rows.append((r, load, serial, serial_cpu, load2, startup, work, shutdown, worker_cpu, main_cpu))
            print(f"round {r}: serial {serial:.1f} s (load {load}); cluster start {startup:.1f} s, "
                  f"sweep {work:.1f} s, stop {shutdown:.1f} s (load {load2})", flush=True)

        import pyarrow.parquet as pq

        a = pq.read_table(tables["serial"] / "runs.parquet")
        b = pq.read_table(tables["dask"] / "runs.parquet")
        keep = [c for c in a.column_names if c not in TIMING_COLUMNS]
        identical = a.column_names == b.column_names and a.select(keep).equals(b.select(keep))
        per_run = sorted(a.column("wall_time_s").to_pylist())
        median_run = per_run[len(per_run) // 2]

    n = args.runs
    out = ["", "| round | load (1/5/15 min) | serial loop | per run | local cluster, start + sweep + stop | "
           "per run | speed-up (sweep only) | speed-up (with start/stop) | CPU per run, serial / workers / "
           "client+scheduler |",
           "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r, load, serial, cpu, load2, startup, work, shutdown, wcpu, mcpu in rows:
        total = startup + work + shutdown
        out.append(f"| {r} | {load} / {load2} | {serial:.1f} s (CPU {cpu:.1f} s) | {1e3 * serial / n:.1f} ms | "
                   f"{startup:.1f} + {work:.1f} + {shutdown:.1f} = {total:.1f} s | {1e3 * work / n:.1f} ms | "
                   f"{serial / work:.2f}x | {serial / total:.2f}x | {1e3 * cpu / n:.1f} / {1e3 * wcpu / n:.1f} / "
                   f"{1e3 * mcpu / n:.1f} ms |")
    out += ["", f"median wall time of one run inside the serial loop: {1e3 * median_run:.1f} ms",
            f"results of the serial loop and the cluster identical (all columns but wall times): "
            f"{'yes' if identical else 'NO'}"]
    print("\n".join(out))
    if args.save:
        save_report("\n".join(lines + out) + "\n", args.out)
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
