"""Helpers shared by the benchmark scripts: machine description, interleaved
batch timing and the statistics over batches.

The scripts are run as ``python bench/<script>.py`` and import this module
through their own folder on ``sys.path`` (like ``_numpy_reference``).
"""

from __future__ import annotations

import functools
import gc
import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Callable, Dict, Hashable, List, Mapping, Sequence, Tuple, TypeVar, Union

import numpy as np

K = TypeVar("K", bound=Hashable)  # the name of a timed method
# One timed batch, called without arguments: ``fn() -> ns per call``. Typed ``Callable[..., float]``
# because the scripts bind loop variables as lambda defaults (``lambda c=c: ...``), which mypy
# does not match to ``Callable[[], float]``.
Batch = Callable[..., float]
Samples = Union[Sequence[float], np.ndarray]  # per-batch values

# --------------------------------------------------------------------------
# machine / report
# --------------------------------------------------------------------------


def _version(pkg: str) -> str:
    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine_info() -> List[str]:
    """Lines describing the machine and the versions of what is benchmarked."""
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    gov = "?"
    try:
        gov = Path("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor").read_text().strip()
    except OSError:
        pass
    return [
        f"platform: {platform.platform()}",
        f"CPU: {cpu} ({os.cpu_count()} logical CPUs, governor {gov})",
        f"python: {platform.python_version()} ({platform.python_implementation()})",
        f"numpy: {np.__version__}, daqp: {_version('daqp')}, teamstack: {_version('teamstack')}",
    ]


def save_report(report: str, out: Path) -> None:
    """Write the report to ``out`` (parents created) and say so."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report)
    print(f"\nwritten to {out}")


# --------------------------------------------------------------------------
# the C++ timing loops (teamstack_bench, built only for benchmarks)
# --------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
BUILD_HINT = "build it with: BENCH=1 bash scripts/dev-build.sh (writes build/dev/bench/teamstack_bench*.so)"


@functools.lru_cache(maxsize=None)
def bench_ext():
    """The ``teamstack_bench`` module (C++ loops timing ``solve_hierarchy`` and
    ``Controller.step`` on teamstack's own objects), or ``(None, why)``.

    It is looked up on ``sys.path``, then in ``build/*/bench/`` of this source
    tree. It must come from the same source as the imported ``teamstack``: the
    versions are compared."""
    import importlib
    import sys

    try:
        import teamstack  # noqa: F401  (registers the core types the loops take)
    except Exception as exc:  # ImportError, or a broken extension module
        return None, f"import teamstack failed: {type(exc).__name__}: {exc}"
    try:
        mod = importlib.import_module("teamstack_bench")
    except ImportError:
        found = sorted(ROOT.glob("build/*/bench/teamstack_bench*.so"), key=lambda p: p.stat().st_mtime)
        if not found:
            return None, "teamstack_bench is not built; " + BUILD_HINT
        sys.path.insert(0, str(found[-1].parent))
        mod = importlib.import_module("teamstack_bench")
    if mod.core_version != teamstack.__version__:
        return None, (f"teamstack_bench {mod.core_version} does not match teamstack {teamstack.__version__}; "
                      + BUILD_HINT)
    return mod, f"C++ loops from {mod.__file__}"


# --------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------


def py_batch(fn: Callable[[], object], steps: int) -> float:
    """Call ``fn()`` ``steps`` times; ns per call."""
    t0 = time.perf_counter_ns()
    for _ in range(steps):
        fn()
    return (time.perf_counter_ns() - t0) / steps


def interleaved(runs: Mapping[K, Batch], batches: int,
                warmup: int = 1) -> Dict[K, List[float]]:
    """runs: {name: fn() -> ns per call of one batch}; ``warmup`` untimed rounds,
    then ``batches`` rounds in rotating order (reversed every other round), GC off
    -> {name: [ns per call, one per batch]}."""
    names = list(runs)
    for _ in range(warmup):
        for n in names:
            runs[n]()
    out: Dict[K, List[float]] = {n: [] for n in names}
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for k in range(batches):
            s = k % len(names)
            order = names[s:] + names[:s]
            if k % 2:
                order.reverse()
            for n in order:
                out[n].append(runs[n]())
    finally:
        if gc_was:
            gc.enable()
    return out


# --------------------------------------------------------------------------
# statistics over batches
# --------------------------------------------------------------------------


def med(v: Samples) -> float:
    return float(np.median(np.asarray(v, dtype=float)))


def p90(v: Samples) -> float:
    return float(np.percentile(np.asarray(v, dtype=float), 90))


def med_p90(v: Samples) -> Tuple[float, float]:
    """(median, p90) of the per-batch values."""
    return med(v), p90(v)


def timed(runs: Mapping[K, Batch], batches: int,
          warmup: int) -> Dict[K, Tuple[float, float]]:
    """``interleaved`` reduced to {name: (median, p90)}."""
    return {n: med_p90(v) for n, v in interleaved(runs, batches, warmup).items()}
