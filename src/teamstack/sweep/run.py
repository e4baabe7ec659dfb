"""Running a study: batches of runs on Dask (or in this process), part files, the merge.

Layout of a sweep directory::

    DIR/sweep.json          scenario, sweep definition, versions, progress
    DIR/runs.parquet        one row per finished run (after the merge)
    DIR/parts/*.parquet     finished batches not merged yet (each written atomically)
    DIR/trajectories/run-0000042/   per-run results (--save-trajectories)

Each finished batch is written by the client as one part file (temporary
name, then an atomic rename), so a run is either in a part or not at all.
At the end the parts are merged into ``runs.parquet`` (again atomically) and
then removed. A rerun of the same study into the same directory skips every
run found in ``runs.parquet`` or a part: nothing is lost and nothing is
duplicated after Ctrl-C, a killed worker or a lost cluster.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import signal
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

from ..errors import SweepError
from .spec import RunSpec, Study, flatten_value, load_study, parameter_columns

__all__ = ["SweepError", "SweepOutcome", "run_sweep", "run_batch", "read_runs", "local_cluster", "SWEEP_FILE",
           "RUNS_FILE",
           "SWEEP_FORMAT"]

SWEEP_FORMAT = "teamstack-sweep"
SWEEP_FORMAT_VERSION = 1
SWEEP_FILE = "sweep.json"
RUNS_FILE = "runs.parquet"
PARTS_DIR = "parts"
TRAJECTORIES_DIR = "trajectories"
LEADING = ("run", "seed", "status", "error")
MAX_BATCH = 50
"""At most this many runs per task (so that a part file is written at least every MAX_BATCH runs)."""
BATCHES_PER_WORKER = 4
"""Guided batch sizes: each batch takes about 1/(BATCHES_PER_WORKER * workers) of the runs still to
plan, at most MAX_BATCH and at least 1/(32 * BATCHES_PER_WORKER * workers) of all of them, so the
batches shrink towards the end and the workers finish together (1,000 runs on 2 workers: 38
batches, the last eight of 4 runs)."""
WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.admin.tick.interval": "1s", "distributed.admin.system-monitor.interval": "5s"}
"""Dask configuration of the embedded cluster (scheduler, nannies and workers). Dask's statistical
profiler samples the task thread's stack every 10 ms; on a study of short runs it took about a
sixth of each worker's CPU time (bench/README.md), so it is off. The event-loop tick (20 ms), the
system monitor (0.5 s) and the nannies' memory monitor (0.1 s) only serve diagnostics and the
dashboard; at their defaults an idle 2-worker cluster took about a tenth of a core. Give the same
settings to the workers of an external cluster, e.g.
``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False dask worker ...`` (docs/sweeps.md)."""


class SweepOutcome:
    """What :func:`run_sweep` did: counts, wall time and where the results are."""

    def __init__(self, directory: Path, total: int, done: int, failed: int, new: int, wall_time: float,
                 workers: Optional[int], timings: Optional[Dict[str, float]] = None,
                 worker_cpu_time: Optional[float] = None, worker_start: Optional[str] = None) -> None:
        self.directory = directory
        self.total = total
        self.done = done
        self.failed = failed
        self.new = new
        self.wall_time = wall_time
        self.workers = workers
        self.timings: Dict[str, float] = dict(timings or {})
        """Wall times [s] of the embedded cluster: ``cluster_start`` (from its start, in a
        thread, to its workers' being ready), ``cluster_wait`` (how long the sweep waited for
        it after drawing the runs), ``cluster_stop`` (its stop, in a thread, while the sweep
        merges its part files) and ``cluster_stop_wait`` (how long the sweep waited for the
        stop after the merge); empty without one."""
        self.worker_cpu_time = worker_cpu_time
        self.worker_start = worker_start
        """How the embedded cluster's workers started: ``"fork"`` (forked from this process) or
        ``"nanny"`` (fresh processes started by Dask's nannies); None without one."""
        """CPU time [s] of the embedded cluster's worker processes, summed, from their start
        (imports included) to the end of the sweep; None without one."""

    @property
    def complete(self) -> bool:
        return self.done == self.total

    @property
    def runs_path(self) -> Path:
        return self.directory / RUNS_FILE

    def table(self):
        """``runs.parquet`` as a :class:`pyarrow.Table`."""
        return read_runs(self.directory)

    def __repr__(self) -> str:
        return (f"SweepOutcome({self.directory}, {self.done}/{self.total} runs, {self.failed} failed, "
                f"{self.wall_time:.1f} s)")


# --------------------------------------------------------------------------
# one batch (runs on a worker)
# --------------------------------------------------------------------------


def _describe(overrides: Dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in overrides.items())


def run_batch(scenario: Any, runs: Sequence[RunSpec], success: Dict[str, float],
              save_trajectories: bool = False) -> Tuple[List[Dict[str, Any]], List[Any]]:
    """Simulate ``runs`` (applying each run's values to ``scenario``); one row per run.

    A run that raises is recorded (``status = 'failed'``, ``error`` names the
    run, its values and the exception) and the batch goes on. Returns the rows
    and, with ``save_trajectories``, the results (None for failed runs).
    """
    import teamstack  # the compiled core, imported on the worker

    from .metrics import metrics_row
    from .overrides import apply_overrides

    rows: List[Dict[str, Any]] = []
    results: List[Any] = []
    for spec in runs:
        row: Dict[str, Any] = {"run": spec.run, "seed": spec.seed, "status": "ok", "error": None}
        for path, value in spec.overrides.items():
            if path != "simulation.seed":
                row.update(flatten_value(path, value))
        start = time.perf_counter()
        cpu = time.thread_time()
        result = None
        try:
            sc = apply_overrides(scenario, spec.overrides)
            result = teamstack.simulate(sc)
            row.update(metrics_row(result.summary, **success))
        except Exception as exc:  # noqa: BLE001 - every failure of a run is recorded, the sweep goes on
            row["status"] = "failed"
            row["error"] = (f"run {spec.run} ({_describe(spec.overrides)}): {type(exc).__name__}: {exc}")
            result = None
        row["wall_time_s"] = time.perf_counter() - start
        row["cpu_time_s"] = time.thread_time() - cpu
        rows.append(row)
        results.append(result if save_trajectories else None)
    return rows, results


def warm() -> None:
    """Import what :func:`run_batch` needs, so that a worker's first batch runs at full speed.

    The embedded cluster's workers call it while they start (``dask_setup``, the
    preload hook below); about 0.3 s of CPU per worker, paid once, otherwise paid by
    the first batch.
    """
    import numpy.ma  # noqa: F401 - np.median (the summaries) imports it on first use

    import teamstack  # noqa: F401 - the compiled core, the scenario models

    from . import metrics, overrides  # noqa: F401


def dask_setup(worker: Any = None) -> None:
    """Dask's preload hook: ``dask worker --preload teamstack.sweep.run`` warms a worker
    as it starts (:func:`warm`); the embedded cluster preloads it."""
    warm()


# --------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------


def _atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Write ``path`` through teamstack's safe writer (``results/output.py``): a
    temporary sibling renamed into place, recorded in the directory's manifest;
    a file of the user's is refused, never replaced."""
    from ..results.output import output_file

    with output_file(path) as tmp:
        write(tmp)


def _write_json(path: Path, doc: Dict[str, Any]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2, allow_nan=False)
            fh.write("\n")
    _atomic_write(path, write)


def _table(rows: List[Dict[str, Any]]) -> Any:  # a pyarrow.Table
    import pyarrow as pa

    names: List[str] = []
    seen = set()
    for row in rows:
        for k in row:
            if k not in seen:
                seen.add(k)
                names.append(k)
    columns = {k: [row.get(k) for row in rows] for k in names}
    arrays = {}
    for k, values in columns.items():
        if k in ("run", "seed"):
            arrays[k] = pa.array(values, type=pa.int64())
        elif any(isinstance(v, float) for v in values) and all(
                v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values):
            arrays[k] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
        else:
            arrays[k] = pa.array(values)
    return pa.table(arrays)


def _write_parquet(path: Path, table: Any) -> None:
    import pyarrow.parquet as pq

    _atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def _versions() -> Dict[str, Optional[str]]:
    from importlib import metadata

    out: Dict[str, Optional[str]] = {"python": platform.python_version()}
    try:
        import teamstack
        out["teamstack"] = getattr(teamstack, "__version__", None)
    except ImportError:  # pragma: no cover
        out["teamstack"] = None
    for pkg in ("numpy", "dask", "distributed", "pyarrow", "pydantic"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def _read_json(path: Path) -> Optional[Dict[str, Any]]:
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _prepare(directory: Path, study: Study) -> Dict[str, Any]:
    """Create or reopen the sweep directory; refuse one that is not this study's."""
    sweep_file = directory / SWEEP_FILE
    if directory.exists() and not directory.is_dir():
        raise SweepError(f"{directory}: exists and is not a directory")
    if directory.is_dir():
        doc = _read_json(sweep_file) if sweep_file.exists() else None
        if sweep_file.exists() and (doc is None or doc.get("format") != SWEEP_FORMAT):
            raise SweepError(f"{sweep_file}: not a teamstack sweep file; choose another --out directory")
        if doc is not None:
            if doc.get("fingerprint") != study.fingerprint():
                raise SweepError(f"{directory}: holds another sweep ({doc.get('name')!r}, "
                                 f"{doc.get('runs')} runs, different scenario or sweep definition); "
                                 "choose another --out directory to run this one")
            return doc
        if any(directory.iterdir()):
            raise SweepError(f"{directory}: is not empty and holds no {SWEEP_FILE}; a sweep only writes into a "
                             "new or empty directory (or resumes its own); choose another --out directory")
    directory.mkdir(parents=True, exist_ok=True)
    doc = {
        "format": SWEEP_FORMAT,
        "version": SWEEP_FORMAT_VERSION,
        "name": study.name,
        "source": study.source,
        "fingerprint": study.fingerprint(),
        "runs": study.n_runs,
        "base_seed": study.base_seed,
        "seeds": "numpy.random.SeedSequence(base_seed).spawn(runs)[run]",
        "parameters": [p for p, _ in study.parameters],
        "parameter_columns": parameter_columns(study),
        "sweep": study.definition(),
        "scenario": study.scenario.to_dict(),
        "versions": _versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "status": {"done": 0, "failed": 0, "complete": False},
    }
    _write_json(sweep_file, doc)
    return doc


def _part_files(directory: Path) -> List[Path]:
    parts = directory / PARTS_DIR
    if not parts.is_dir():
        return []
    return sorted(p for p in parts.iterdir() if p.name.startswith("part-") and p.suffix == ".parquet")


def _finished(directory: Path) -> Tuple[set, int]:
    """Run ids already recorded (runs.parquet and parts) and how many of them failed."""
    import pyarrow.parquet as pq

    done: set = set()
    failed: set = set()
    files = ([directory / RUNS_FILE] if (directory / RUNS_FILE).is_file() else []) + _part_files(directory)
    for f in files:
        try:
            t = pq.read_table(f, columns=["run", "status"])
        except Exception as exc:  # noqa: BLE001
            raise SweepError(f"{f}: cannot read ({exc}); move it away and rerun") from None
        for run, status in zip(t.column("run").to_pylist(), t.column("status").to_pylist()):
            done.add(run)
            if status != "ok":
                failed.add(run)
    return done, len(failed)


def _merge(directory: Path, columns_first: Sequence[str]) -> Tuple[int, int]:
    """Merge runs.parquet and the parts into runs.parquet (sorted by run, one row per run)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    runs_path = directory / RUNS_FILE
    parts = _part_files(directory)
    sources = ([runs_path] if runs_path.is_file() else []) + parts
    if not sources:
        return 0, 0
    tables = [pq.read_table(f) for f in sources]
    table = pa.concat_tables(tables, promote_options="permissive")
    # one row per run: the first copy (a batch recomputed after a lost worker is identical)
    runs = table.column("run").to_pylist()
    first: Dict[int, int] = {}
    for i, r in enumerate(runs):
        first.setdefault(r, i)
    keep = sorted(first.values(), key=lambda i: runs[i])
    table = table.take(pa.array(keep, type=pa.int64()))
    names = list(table.column_names)
    order = [c for c in LEADING if c in names] + [c for c in columns_first if c in names and c not in LEADING]
    order += [c for c in names if c not in order]
    table = table.select(order)
    if not parts and runs_path.is_file():
        return table.num_rows, int(pc.sum(pc.not_equal(table.column("status"), "ok")).as_py() or 0)
    _write_parquet(runs_path, table)
    _remove_parts(directory, parts)
    failed = int(pc.sum(pc.not_equal(table.column("status"), "ok")).as_py() or 0)
    return table.num_rows, failed


def _remove_parts(directory: Path, parts: List[Path]) -> None:
    """Remove the merged part files, and ``parts/`` itself when it holds nothing
    else than teamstack's own files (a file of the user's keeps it)."""
    from ..results.output import MANIFEST, owned_entries

    pdir = directory / PARTS_DIR
    owned = owned_entries(pdir) or set()
    for p in parts:
        if p.name in owned:
            p.unlink()
    with contextlib.suppress(OSError):
        left = [e.name for e in pdir.iterdir()]
        if set(left) <= {MANIFEST}:
            for name in left:
                (pdir / name).unlink()
            pdir.rmdir()


def read_runs(directory: Union[str, os.PathLike]) -> Any:  # a pyarrow.Table
    """``DIR/runs.parquet`` as a :class:`pyarrow.Table` (raises SweepError when missing)."""
    import pyarrow.parquet as pq

    path = Path(directory) / RUNS_FILE
    if not path.is_file():
        raise SweepError(f"{path}: missing; not a finished sweep directory (run 'teamstack sweep' first)")
    try:
        return pq.read_table(path)
    except Exception as exc:  # noqa: BLE001
        raise SweepError(f"{path}: cannot read: {exc}") from None


# --------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------


def _batches(todo: List[RunSpec], n_workers: int, batch_size: Optional[int]) -> List[List[RunSpec]]:
    """``todo`` cut into tasks: ``batch_size`` runs each, or guided sizes (see BATCHES_PER_WORKER).

    Dask starts the tasks in the order they are submitted, so the large ones run
    first and the small ones fill in at the end: a worker that finishes early
    takes the next small batch instead of waiting for the other's last large one.
    """
    if batch_size is not None:
        return [todo[i:i + batch_size] for i in range(0, len(todo), batch_size)]
    out: List[List[RunSpec]] = []
    start = 0
    share = BATCHES_PER_WORKER * max(n_workers, 1)
    smallest = min(MAX_BATCH, math.ceil(len(todo) / (32 * share)))
    while start < len(todo):
        size = max(smallest, min(MAX_BATCH, math.ceil((len(todo) - start) / share)))
        out.append(todo[start:start + size])
        start += size
    return out


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_sweep(study: Union[Study, str, os.PathLike], out: Union[str, os.PathLike], *, client: Any = None,
              scheduler: Optional[str] = None, workers: Optional[int] = None, serial: bool = False,
              batch_size: Optional[int] = None, save_trajectories: bool = False, dashboard: bool = False,
              progress: bool = True) -> SweepOutcome:
    """Run (or resume) ``study`` into the directory ``out``; see :func:`teamstack.sweep`."""
    if not isinstance(study, Study):
        study = load_study(study)
    if batch_size is not None and batch_size < 1:
        raise SweepError(f"batch size: expected an integer >= 1, got {batch_size}")
    if workers is not None and workers < 1:
        raise SweepError(f"workers: expected an integer >= 1, got {workers}")
    directory = Path(out)
    doc = _prepare(directory, study)
    start = time.perf_counter()
    starting: Optional[_Starting] = None
    if not serial and client is None and scheduler is None and not (doc.get("status") or {}).get("complete"):
        # the embedded cluster starts (and its workers warm up) while the runs are drawn
        starting = _Starting(workers, dashboard)
    try:
        return _run_sweep(study, directory, doc, start, starting, client=client, scheduler=scheduler,
                          workers=workers, serial=serial, batch_size=batch_size,
                          save_trajectories=save_trajectories, dashboard=dashboard, progress=progress)
    except BaseException:
        if starting is not None:
            with contextlib.suppress(Exception):  # the sweep's own error is the one to report
                starting.close()
        raise


def _run_sweep(study: Study, directory: Path, doc: Dict[str, Any], start: float, starting: Optional[_Starting], *,
               client: Any, scheduler: Optional[str], workers: Optional[int], serial: bool,
               batch_size: Optional[int], save_trajectories: bool, dashboard: bool,
               progress: bool) -> SweepOutcome:
    done, _ = _finished(directory)
    plan = study.plan()
    todo = [r for r in plan if r.run not in done]
    success = study.sweep.success.model_dump()
    new = 0
    lost: List[str] = []
    n_workers: Optional[int] = None

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(plan), initial=len(plan) - len(todo), unit="run", desc=study.name,
                   file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
    failed_now = [0]

    def record(rows: List[Dict[str, Any]], results: List[Any]) -> None:
        nonlocal new
        if not rows:
            return
        parts = directory / PARTS_DIR
        parts.mkdir(exist_ok=True)
        if save_trajectories:
            tdir = directory / TRAJECTORIES_DIR
            tdir.mkdir(exist_ok=True)
            for row, result in zip(rows, results):
                if result is not None:
                    result.save(tdir / f"run-{row['run']:07d}")
        _write_parquet(parts / f"part-{rows[0]['run']:07d}-{uuid.uuid4().hex[:8]}.parquet", _table(rows))
        new += len(rows)
        failed_now[0] += sum(r["status"] != "ok" for r in rows)
        if bar is not None:
            bar.update(len(rows))
            bar.set_postfix(failed=failed_now[0], refresh=False)

    worker_cpu: Optional[float] = None
    try:
        if todo:
            if serial:
                n_workers = 0
                for batch in _batches(todo, 1, batch_size):
                    record(*run_batch(study.scenario, batch, success, save_trajectories))
            else:
                n_workers, lost, worker_cpu = _run_dask(study, todo, success, save_trajectories, record,
                                                        client=client, scheduler=scheduler, starting=starting,
                                                        batch_size=batch_size, dashboard=dashboard)
    finally:
        if bar is not None:
            bar.close()
        total_done, failed = _merge(directory, doc.get("parameter_columns") or [])
        doc["status"] = {"done": total_done, "failed": failed, "complete": total_done == len(plan),
                         "last_wall_time_s": round(time.perf_counter() - start, 3),
                         "last_workers": n_workers, "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        if starting is not None:
            doc["status"]["last_worker_start"] = starting.worker_start  # "fork" or "nanny"
        _write_json(directory / SWEEP_FILE, doc)
    if starting is not None:
        starting.close()  # stopped here, so that the sweep's wall time includes the stop
    outcome = SweepOutcome(directory, len(plan), total_done, failed, new, time.perf_counter() - start, n_workers,
                           timings=starting.timings if starting is not None else None, worker_cpu_time=worker_cpu,
                           worker_start=starting.worker_start if starting is not None else None)
    if lost:
        raise SweepError(f"{len(plan) - total_done} of {len(plan)} runs did not finish: {lost[0]}"
                         + (f" (and {len(lost) - 1} more batches)" if len(lost) > 1 else "")
                         + f"; the {total_done} finished runs are saved; rerun the same command to run the rest")
    return outcome


class _Starting:
    """The embedded cluster, started in a thread (so that the client draws the runs meanwhile).

    Its ``n`` workers are processes of one thread each. Where this process can
    fork safely (Linux, no other Python thread running yet: what ``teamstack
    sweep`` is when it starts), they are forked from it first, before any
    thread exists, and wait on a pipe for the scheduler's address: they start
    with teamstack, numpy and the study already imported and laid out, in
    about 0.05 s of CPU each instead of the 0.7 s a fresh interpreter needs to
    import Dask and teamstack. Then a scheduler without workers
    (``LocalCluster(n_workers=0)``) starts in a thread and the workers connect
    to it as ``dask worker`` processes do. Otherwise (another platform, threads
    already running, e.g. in a process that ran Dask before) Dask's nannies
    start the workers as fresh processes (:func:`local_cluster`), preloaded.
    """

    def __init__(self, workers: Optional[int], dashboard: bool) -> None:
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            raise SweepError("sweeps run on Dask: install it with pip install 'teamstack[sweep]' "
                             "(dask[distributed], pyarrow), or run in this process with --serial")
        import distributed  # noqa: F401 - imported once here: the forked workers start with it (it starts no thread)

        self.n_workers = workers or _cores()
        self.cluster: Any = None
        self.client: Any = None
        self.error: Optional[BaseException] = None
        self.timings: Dict[str, float] = {}
        self._t0 = time.perf_counter()
        self._closed = False
        self._stopping: Optional[threading.Thread] = None
        self._stop_error: Optional[BaseException] = None
        self.forked = _fork_workers(self.n_workers)
        """(pid, pipe) of each forked worker, or None when the nannies start them."""
        self.worker_start = "nanny" if self.forked is None else "fork"
        self._thread = threading.Thread(target=self._start, args=(dashboard,),
                                        name="teamstack-sweep-cluster", daemon=True)
        self._thread.start()

    def _start(self, dashboard: bool) -> None:
        try:
            import distributed

            cluster = _local_cluster(0 if self.forked is not None else self.n_workers, dashboard=dashboard)
            try:
                self.client = distributed.Client(cluster)
                if self.forked is not None:
                    address = (cluster.scheduler_address + "\n").encode()
                    for _, pipe in self.forked:
                        os.write(pipe, address)
                    try:
                        self.client.wait_for_workers(self.n_workers, timeout=60)
                    except TimeoutError:
                        raise SweepError(f"the local cluster's {self.n_workers} workers did not connect within "
                                         "60 s; try --serial or --scheduler") from None
            except BaseException:
                if self.client is not None:
                    self.client.close()
                cluster.close()
                self._reap()
                raise
            self.cluster = cluster
        except BaseException as exc:  # noqa: BLE001 - handed to the sweep's thread by wait()
            self.error = exc
        self.timings["cluster_start"] = time.perf_counter() - self._t0

    def _reap(self) -> None:
        """Wait for the forked workers to exit (the scheduler's close tells them to), at most
        a few seconds, then kill what is left; close their pipes."""
        if not self.forked:
            return
        deadline = time.perf_counter() + 5.0
        for pid, pipe in self.forked:
            with contextlib.suppress(OSError):
                os.close(pipe)  # a worker that never got the address exits on this
            while True:
                try:
                    done, _ = os.waitpid(pid, os.WNOHANG)
                except ChildProcessError:
                    break
                if done:
                    break
                if time.perf_counter() > deadline:
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGKILL)
                    with contextlib.suppress(ChildProcessError):
                        os.waitpid(pid, 0)
                    break
                time.sleep(0.005)
        self.forked = []

    def wait(self) -> Any:
        """The client of the started cluster (raises what its start raised)."""
        t = time.perf_counter()
        self._thread.join()
        self.timings["cluster_wait"] = time.perf_counter() - t
        if self.error is not None:
            raise self.error
        return self.client

    def stop_in_background(self) -> None:
        """Start stopping the cluster (in a thread: the sweep merges its parts meanwhile)."""
        if self._stopping is None and not self._closed:
            self._stopping = threading.Thread(target=self._stop, name="teamstack-sweep-cluster-stop", daemon=True)
            self._stopping.start()

    def close(self) -> None:
        """Stop the cluster (or wait for :meth:`stop_in_background` to have stopped it)."""
        t = time.perf_counter()
        if self._stopping is not None:
            self._stopping.join()
        elif not self._closed:
            self._stop()
        if self._stop_error is not None:
            error, self._stop_error = self._stop_error, None
            raise error
        self.timings.setdefault("cluster_stop_wait", time.perf_counter() - t)

    def _stop(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._thread.join()
        t = time.perf_counter()
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()  # the scheduler tells every worker to close, forked ones too
        except BaseException as exc:  # noqa: BLE001 - raised by close() in the sweep's thread
            self._stop_error = exc
        finally:
            self._reap()
        self.timings["cluster_stop"] = time.perf_counter() - t


def local_cluster(workers: Optional[int] = None, *, dashboard: bool = False) -> Any:  # a distributed.LocalCluster
    """A local cluster as ``teamstack sweep`` starts it when it cannot fork its
    workers (see :class:`_Starting`): ``workers`` processes (default: one per
    core) of one thread each, started by Dask's nannies, on 127.0.0.1; the
    dashboard (on 127.0.0.1:8787) only when asked."""
    return _local_cluster(workers or _cores(), dashboard=dashboard)


def _local_cluster(n_workers: int, *, dashboard: bool) -> Any:  # a distributed.LocalCluster
    import logging

    import dask.config
    import distributed

    with dask.config.set(WORKER_CONFIG):  # the scheduler and the nannies read it when they start
        config = dask.config.merge(dask.config.config)
        return distributed.LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address="127.0.0.1:8787" if dashboard else None, silence_logs=logging.ERROR,
            # without the dashboard the scheduler's small HTTP server takes any free port
            scheduler_kwargs=None if dashboard else {"dashboard_address": "127.0.0.1:0"},
            # each worker's nanny gives its worker this configuration (it replaces top-level keys: a full copy)
            config=config,
            preload=["teamstack.sweep.run"])  # dask_setup: imports what a batch needs while the worker starts


def _fork_workers(n: int) -> Optional[List[Tuple[int, int]]]:
    """``n`` worker processes forked from this one, each waiting for the scheduler's address
    on a pipe; None where forking is not safe: not Linux, or other Python threads running
    (a thread holding a lock at the fork would leave it locked in the child forever). The
    native threads of numpy's BLAS handle a fork themselves (pthread_atfork)."""
    if sys.platform != "linux" or not hasattr(os, "fork") or threading.active_count() > 1:
        return None
    import warnings

    for stream in (sys.stdout, sys.stderr):  # nothing buffered is written twice
        with contextlib.suppress(Exception):
            stream.flush()
    children: List[Tuple[int, int]] = []
    with warnings.catch_warnings():
        # Python >= 3.12 warns on a fork while any thread runs; the BLAS threads are fork-safe
        warnings.simplefilter("ignore", DeprecationWarning)
        for _ in range(n):
            read_end, write_end = os.pipe()
            pid = os.fork()
            if pid == 0:  # the worker
                code = 1
                try:
                    os.close(write_end)
                    for _, pipe in children:
                        os.close(pipe)
                    _forked_worker(read_end, n)
                    code = 0
                except BaseException:  # noqa: BLE001 - reported, then this process ends
                    import traceback

                    traceback.print_exc()
                finally:
                    os._exit(code)  # never the client's atexit handlers, nor its buffers
            os.close(read_end)
            children.append((pid, write_end))
    return children


def _forked_worker(pipe: int, n_workers: int) -> None:
    """The body of a forked worker: read the scheduler's address, run a Dask worker of one
    thread (the embedded cluster's configuration, its share of the memory as a LocalCluster
    gives it) until the scheduler closes it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's: it stops the cluster
    data = b""
    while not data.endswith(b"\n"):
        chunk = os.read(pipe, 4096)
        if not chunk:
            return  # the client stopped before its scheduler started
        data += chunk
    address = data.decode().strip()

    def parent_gone() -> None:  # the pipe's other end closes with the client process: exit at once
        with contextlib.suppress(OSError):
            os.read(pipe, 1)
        os._exit(1)

    threading.Thread(target=parent_gone, daemon=True).start()
    import asyncio
    import logging

    import dask.config
    import distributed

    logging.getLogger("distributed").setLevel(logging.ERROR)
    dask.config.set(WORKER_CONFIG)
    warm()

    async def serve() -> None:
        from distributed.system import MEMORY_LIMIT

        async with distributed.Worker(address, nthreads=1, host="127.0.0.1", dashboard=False,
                                      memory_limit=int(MEMORY_LIMIT / n_workers)) as worker:
            await worker.finished()

    asyncio.run(serve())


def _run_dask(study: Study, todo: List[RunSpec], success: Dict[str, float], save_trajectories: bool,
              record: Callable[..., Any], *, client: Any, scheduler: Optional[str], starting: Optional[_Starting],
              batch_size: Optional[int], dashboard: bool) -> Tuple[int, List[str], Optional[float]]:
    try:
        import distributed
    except ImportError:
        raise SweepError("sweeps run on Dask: install it with pip install 'teamstack[sweep]' "
                         "(dask[distributed], pyarrow), or run in this process with --serial") from None

    own_client = None
    try:
        if client is None:
            if scheduler is not None:
                try:
                    own_client = distributed.Client(scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise SweepError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
                client = own_client
            else:
                assert starting is not None  # run_sweep starts the embedded cluster
                client = starting.wait()
                if dashboard:
                    print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr)
        n_workers = max(1, len(client.scheduler_info(n_workers=-1).get("workers", {})))
        batches = _batches(todo, n_workers, batch_size)
        tag = study.fingerprint()[:10]
        futures = {}
        for batch in batches:
            key = f"teamstack-sweep-{tag}-{batch[0].run}-{batch[-1].run}-{uuid.uuid4().hex[:6]}"
            futures[client.submit(run_batch, study.scenario, batch, success, save_trajectories, key=key,
                                  pure=False)] = batch
        lost: List[str] = []
        try:
            # as_completed waits on a condition: this process stays idle between batches
            for future in distributed.as_completed(list(futures)):
                batch = futures.pop(future)
                try:
                    rows, results = future.result()
                except (KeyboardInterrupt, SystemExit):
                    raise
                except Exception as exc:  # noqa: BLE001 - a whole batch lost (worker died repeatedly, ...)
                    if _cluster_gone(exc):
                        raise
                    lost.append(f"runs {batch[0].run}..{batch[-1].run}: {type(exc).__name__}: {exc}")
                    continue
                finally:
                    future.release()
                record(rows, results)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as exc:  # noqa: BLE001
            if not _cluster_gone(exc):
                raise
            raise SweepError(f"lost the Dask cluster ({type(exc).__name__}: {exc}); the finished runs are saved; "
                             "rerun the same command to run the rest") from None
        finally:
            for f in futures:
                f.cancel()
        worker_cpu = None
        if starting is not None:  # the embedded cluster's workers: their CPU time, imports included
            with contextlib.suppress(Exception):
                worker_cpu = float(sum(client.run(time.process_time).values()))
            starting.stop_in_background()
        return n_workers, lost, worker_cpu
    finally:
        if own_client is not None:
            own_client.close()


def _cluster_gone(exc: BaseException) -> bool:
    from distributed.comm.core import CommClosedError

    return isinstance(exc, (CommClosedError, OSError, TimeoutError)) or "CancelledError" in type(exc).__name__
