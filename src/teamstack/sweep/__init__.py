"""Parameter sweeps and Monte Carlo studies of scenarios, run on Dask.

>>> import teamstack as ts
>>> outcome = ts.sweep("exp1_montecarlo", "out/mc")              # doctest: +SKIP
>>> outcome = ts.sweep("study.yaml", "out/s", client=client)     # an existing dask.distributed.Client
>>> table = outcome.table()                                      # pyarrow.Table of runs.parquet

The ``sweep:`` block (:mod:`teamstack.sweep.spec`), the runner and its
directory layout (:mod:`teamstack.sweep.run`), the metric columns
(:mod:`teamstack.sweep.metrics`) and the report
(:mod:`teamstack.sweep.reporting`) are described in ``docs/sweeps.md``. Dask and
pyarrow are imported only when a sweep runs (``pip install 'teamstack[sweep]'``).
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .reporting import report
    from .run import SweepOutcome, read_runs
    from .spec import bundled_studies, load_study

__all__ = ["sweep", "load_study", "report", "read_runs", "bundled_studies"]


def sweep(study: Any, out: Any, *, client: Any = None, scheduler: Any = None, workers: Any = None,
          serial: bool = False, batch_size: Any = None, save_trajectories: bool = False, dashboard: bool = False,
          progress: bool = True) -> SweepOutcome:
    """Run (or resume) a study and write ``out/runs.parquet`` and ``out/sweep.json``.

    Parameters
    ----------
    study
        A :class:`~teamstack.sweep.spec.Study`, a scenario file with a
        ``sweep:`` block, a study file or a bundled study name.
    out
        The sweep directory: new, empty, or this study's own (then only the
        runs not finished yet are run).
    client
        An existing ``dask.distributed.Client`` to run on. Without it,
        ``scheduler`` (``"tcp://host:8786"``) connects to a running cluster,
        else an embedded local cluster is started (processes, one thread
        each, ``workers`` of them, default one per core, no dashboard unless
        ``dashboard``); ``serial=True`` runs in this process without Dask.
    batch_size
        Runs per Dask task (default: a quarter of the runs per worker, at most 50).
    save_trajectories
        Also save each run's full result under ``out/trajectories/run-NNNNNNN/``.

    Returns
    -------
    SweepOutcome
        Counts (``total``, ``done``, ``failed``, ``new``), ``wall_time`` and ``table()``.
    """
    from .run import run_sweep

    return run_sweep(study, out, client=client, scheduler=scheduler, workers=workers, serial=serial,
                     batch_size=batch_size, save_trajectories=save_trajectories, dashboard=dashboard,
                     progress=progress)


def __getattr__(name: str) -> Any:
    if name in ("load_study", "bundled_studies"):
        from . import spec
        return getattr(spec, name)
    if name == "read_runs":
        from .run import read_runs
        return read_runs
    if name == "report":
        from .reporting import report
        return report
    raise AttributeError(name)


class _Package(types.ModuleType):
    """``teamstack.sweep`` is both this package and, called, :func:`sweep`."""

    def __call__(self, *args: Any, **kwargs: Any) -> SweepOutcome:
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _Package
