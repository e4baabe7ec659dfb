"""``teamstack sweep-report DIR``: a table of the metrics and figures of a finished sweep.

Figures (PNG, written into DIR):

- ``distributions.png``: a histogram of each metric over the runs (ratios of
  the TBG tasks' errors at t_f to their δ-residuals, largest velocity jump,
  obstacle clearances, robot-pair distances and clearances to their safety
  distances, safety-distance contacts, step time), with the success threshold
  drawn where it applies;
- ``success_vs_parameters.png``: the success rates (all, arrived, clear)
  against each swept parameter column, per value for a few distinct values,
  else per decile bin.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from .run import SWEEP_FILE, SweepError, _atomic_write, _read_json, read_runs

__all__ = ["report", "format_table", "metric_columns"]

_FLAGS = ("success", "success.arrived", "success.clear")


def _column(table: Any, name: str) -> np.ndarray:
    values = table.column(name).to_pylist()
    return np.array([np.nan if v is None else float(v) for v in values], dtype=float)


def metric_columns(table: Any, params: Sequence[str]) -> List[str]:
    """Numeric metric columns (not the run id, seed, parameters or flags)."""
    import pyarrow as pa

    out = []
    for field in table.schema:
        name = field.name
        if (name in ("run", "seed") or name in params or name.startswith("success") or name.endswith("error_end")
                or name.endswith(".safety_distance")):  # (a property of the pair's task, not a measurement)
            continue
        if pa.types.is_floating(field.type) or pa.types.is_integer(field.type):
            out.append(name)
    return out


def _stats(x: np.ndarray) -> Tuple[int, float, float, float, float]:
    x = x[np.isfinite(x)]
    if not x.size:
        return 0, math.nan, math.nan, math.nan, math.nan
    return int(x.size), float(x.min()), float(np.median(x)), float(np.percentile(x, 95)), float(x.max())


def _g(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.4g}"


def format_table(table: Any, doc: Dict[str, Any]) -> str:
    """The text table printed by ``teamstack sweep-report``."""
    params = list(doc.get("parameter_columns") or [])
    n = table.num_rows
    status = table.column("status").to_pylist()
    ok = sum(s == "ok" for s in status)
    lines = [f"sweep {doc.get('name')!r}: {n} of {doc.get('runs')} runs recorded, {ok} ok, {n - ok} failed"]
    success = (doc.get("sweep") or {}).get("success") or {}
    for flag in _FLAGS:
        if flag in table.column_names:
            v = table.column(flag).to_pylist()
            good = sum(bool(x) for x in v if x is not None)
            meaning = {"success": "arrived and clear",
                       "success.arrived": f"every TBG task within {success.get('residual_ratio_max')} x its "
                                          "delta-residual at t_f",
                       "success.clear": f"every obstacle and robot-pair clearance >= "
                                        f"{success.get('min_clearance')} m"}[flag]
            lines.append(f"  {flag:<16} {good}/{ok} ok runs ({100.0 * good / ok if ok else 0.0:.1f} %): {meaning}")
    contacts = [c for c in table.column_names if c.endswith(".safety_contact")]
    for c in contacts:  # robot pairs inside their safety distance at some sample
        v = table.column(c).to_pylist()
        inside = sum(bool(x) for x in v if x is not None)
        pair = c[len("pair."):-len(".safety_contact")].replace(".", "-")
        lines.append(f"  {pair} closer than its safety distance in {inside}/{ok} ok runs "
                     f"({100.0 * inside / ok if ok else 0.0:.1f} %)")
    metrics = metric_columns(table, params)
    if metrics:
        width = max(len(m) for m in metrics)
        lines.append("")
        lines.append(f"  {'metric':<{width}}  {'n':>5}  {'min':>10}  {'median':>10}  {'p95':>10}  {'max':>10}")
        for m in metrics:
            cnt, lo, med, p95, hi = _stats(_column(table, m))
            lines.append(f"  {m:<{width}}  {cnt:>5}  {_g(lo):>10}  {_g(med):>10}  {_g(p95):>10}  {_g(hi):>10}")
    errors = [e for e in table.column("error").to_pylist() if e]
    if errors:
        lines.append("")
        lines.append(f"  first failure: {errors[0]}")
    return "\n".join(lines)


def _save(fig: Any, path: Path, title: str, top: float) -> Path:
    """Titles and lays out the figure, writes it to ``path`` (atomically) and closes it."""
    import matplotlib.pyplot as plt

    try:
        fig.suptitle(title, fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, top))
        _atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
        return path
    finally:
        plt.close(fig)


def _grid(n: int, cols: int = 4) -> Tuple[Any, List[Any]]:
    import matplotlib.pyplot as plt

    cols = max(1, min(cols, n))
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.8 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def _distributions(table: Any, metrics: List[str], doc: Dict[str, Any], path: Path) -> Optional[Path]:

    # the ratio stands for the error at t_f and the residual; step time by its median
    shown = [m for m in metrics if not m.endswith((".error_at_tf", ".residual")) and m != "step_time_us.max"
             and np.isfinite(_column(table, m)).any()]
    if not shown:
        return None
    success = (doc.get("sweep") or {}).get("success") or {}
    fig, axes = _grid(len(shown))
    for ax, m in zip(axes, shown):
        x = _column(table, m)
        x = x[np.isfinite(x)]
        ax.hist(x, bins=min(40, max(5, int(math.sqrt(x.size)))), color="tab:blue", alpha=0.8)
        lo, hi = float(x.min()), float(x.max())
        span = max(hi - lo, 1e-12)
        threshold = None
        if m.endswith("ratio_to_residual"):
            threshold = success.get("residual_ratio_max")
        elif m.endswith("min_clearance"):
            threshold = success.get("min_clearance", 0.0)
        title = m
        if threshold is not None:
            if lo - span <= threshold <= hi + span:  # only where it does not squash the histogram
                ax.axvline(threshold, color="tab:red", ls="--", lw=1, label=f"threshold {threshold:g}")
                ax.legend(fontsize=7)
            else:
                title += f"\n(all {'below' if hi < threshold else 'above'} the threshold {threshold:g})"
        ax.set_title(title, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_ylabel("runs", fontsize=7)
    return _save(fig, path, f"{doc.get('name')}: metric distributions over {table.num_rows} runs", 0.97)


def _bins(x: np.ndarray) -> Tuple[np.ndarray, List[float]]:
    """Bin index per run and the bin centres: one bin per value for <= 12 values, else deciles."""
    finite = np.isfinite(x)
    values = np.unique(x[finite])
    if values.size <= 12:
        idx = np.full(x.shape, -1)
        idx[finite] = np.searchsorted(values, x[finite])
        return idx, [float(v) for v in values]
    edges = np.unique(np.percentile(x[finite], np.linspace(0, 100, 11)))
    idx = np.full(x.shape, -1)
    idx[finite] = np.clip(np.searchsorted(edges, x[finite], side="right") - 1, 0, len(edges) - 2)
    centres = [0.5 * (edges[k] + edges[k + 1]) for k in range(len(edges) - 1)]
    return idx, centres


def _success_plot(table: Any, params: List[str], path: Path, doc: Dict[str, Any]) -> Optional[Path]:

    flags = [f for f in _FLAGS if f in table.column_names]
    numeric = []
    for p in params:
        if p in table.column_names:
            try:
                x = _column(table, p)
            except (TypeError, ValueError):
                continue
            if np.unique(x[np.isfinite(x)]).size > 1:
                numeric.append(p)
    if not numeric or not flags:
        return None
    ok = np.array([s == "ok" for s in table.column("status").to_pylist()])
    fig, axes = _grid(len(numeric))
    for ax, p in zip(axes, numeric):
        x = _column(table, p)
        idx, centres = _bins(x)
        for flag, style in zip(flags, ("-o", "--s", ":^")):
            v = np.array([bool(b) if b is not None else False for b in table.column(flag).to_pylist()])
            rates = []
            for k in range(len(centres)):
                sel = idx == k
                rates.append(100.0 * np.mean(v[sel] & ok[sel]) if sel.any() else np.nan)
            ax.plot(centres, rates, style, ms=3, lw=1, label=flag)
        ax.set_ylim(-5, 105)
        ax.set_title(p, fontsize=8)
        ax.set_ylabel("success [%]", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7)
    return _save(fig, path, f"{doc.get('name')}: success rate against each swept parameter", 0.96)


def report(directory: Union[str, os.PathLike], *, figures: bool = True) -> Tuple[str, List[Path]]:
    """The table (text) and the figures (written into ``directory``) of a finished sweep."""
    import matplotlib

    directory = Path(directory)
    if not directory.is_dir():
        raise SweepError(f"{directory}: no such directory")
    doc = _read_json(directory / SWEEP_FILE)
    if doc is None:
        raise SweepError(f"{directory / SWEEP_FILE}: missing or unreadable; not a teamstack sweep directory")
    table = read_runs(directory)
    text = format_table(table, doc)
    paths: List[Path] = []
    if figures:
        if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
            matplotlib.use("Agg")
        params = list(doc.get("parameter_columns") or [])
        for p in (_distributions(table, metric_columns(table, params), doc, directory / "distributions.png"),
                  _success_plot(table, params, directory / "success_vs_parameters.png", doc)):
            if p is not None:
                paths.append(p)
    return text, paths
