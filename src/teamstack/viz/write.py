"""Writing figures: formats, the staged output directory, and drawing in
worker processes (forked, costliest first).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Union

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..errors import InvalidArgumentError
from .style import DPI, PLACED


def _save(fig: Figure, path: Path, fmt: str) -> None:
    """Save into a staging directory (the commit makes the set of figures appear).

    The figures of a run set their own margins (_place), so one draw per
    file; the comparison figures are cropped to what they draw."""
    if fig in PLACED:
        fig.savefig(path, format=fmt, dpi=DPI)
    else:
        fig.savefig(path, format=fmt, dpi=DPI, bbox_inches="tight")


def _check_formats(formats: Sequence[str], who: str) -> List[str]:
    if isinstance(formats, str):
        formats = (formats,)
    formats = [f.lower().lstrip(".") for f in formats]
    if not formats:
        raise InvalidArgumentError(f"{who}: expected at least one format, e.g. ('png', 'pdf')")
    supported = FigureCanvasAgg(Figure()).get_supported_filetypes()
    for f in formats:
        if f not in supported:
            raise InvalidArgumentError(f"unknown figure format {f!r}; valid formats: {', '.join(sorted(supported))}")
    return formats


def _write_figures(builders: Dict[str, Any], panels: Sequence[str], out_dir: Union[str, os.PathLike],
                   formats: Sequence[str], force: bool, jobs: Optional[int] = None,
                   finish: Optional[Any] = None) -> List[Path]:
    """Build each panel's figure (``builders[panel]()``), write it to
    ``out_dir/<panel>.<fmt>`` in every format and return the written paths;
    ``finish(stage)``, if given, writes more files and returns their names.

    The figures are added to ``out_dir`` (created if missing) together when
    all are drawn, through :func:`teamstack.results.output.output_directory`:
    a directory teamstack did not write is refused unless ``force``, and no
    file of the user's is ever replaced."""
    from ..results.output import output_directory

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"{out}: exists and is not a directory")
    with output_directory(out, replace=False, force=force) as stage:
        names = [p.name for p in _draw_figures(builders, panels, Path(stage), formats, jobs)]
        if finish is not None:
            names += finish(Path(stage))
    return [out / n for n in names]


def _write_one(builders: Dict[str, Any], panel: str, out: Path, formats: Sequence[str]) -> List[Path]:
    fig = builders[panel]()
    written: List[Path] = []
    try:
        for fmt in formats:
            path = out / f"{panel}.{fmt}"
            _save(fig, path, fmt)
            written.append(path)
    finally:
        fig.clear()
    return written


_COSTLY = ("overview", "errors", "compare_errors", "gains")

# The builders of the figures being written by a pool of forked workers (set
# before the fork, so that workers inherit them instead of unpickling results).
_FORKED_BUILDERS: Dict[str, Any] = {}


def _forked_write(panel: str, out: str, formats: Sequence[str]) -> List[str]:
    return [str(p) for p in _write_one(_FORKED_BUILDERS, panel, Path(out), formats)]


def default_jobs() -> int:
    """Worker processes for the figures: the CPUs this process may use that
    are idle (by the 1-minute load average); 1 when the machine is busy, as
    more workers than idle CPUs only add the cost of starting them."""
    try:
        cpus = max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        cpus = max(os.cpu_count() or 1, 1)
    try:
        busy = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - no load average
        busy = 0.0
    return max(1, min(cpus, int(cpus - busy + 1.0)))


def _draw_figures(builders: Dict[str, Any], panels: Sequence[str], out: Path,
                  formats: Sequence[str], jobs: Optional[int] = None) -> List[Path]:
    """Build each panel's figure (``builders[panel]()``), save it as
    ``out/<panel>.<fmt>`` in every format and return the paths.

    With ``jobs`` > 1 (default: :func:`default_jobs`) and the ``fork`` start
    method available, the figures are drawn in that many worker processes,
    the costliest first."""
    import multiprocessing as mp

    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise InvalidArgumentError(f"jobs: expected a positive number of processes, got {jobs}")
    jobs = min(jobs, len(panels))
    if jobs <= 1 or "fork" not in mp.get_all_start_methods():
        return [p for panel in panels for p in _write_one(builders, panel, out, formats)]
    from concurrent.futures import ProcessPoolExecutor

    global _FORKED_BUILDERS
    _FORKED_BUILDERS = builders
    try:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork")) as pool:
            order = sorted(panels, key=lambda p: p not in _COSTLY)
            futures = {panel: pool.submit(_forked_write, panel, str(out), list(formats)) for panel in order}
            return [Path(p) for panel in panels for p in futures[panel].result()]
    finally:
        _FORKED_BUILDERS = {}
