"""What every figure shares: colours (one per task, one per robot), line styles,
the task facts a figure reads off a result (switches, TBG and rejoin windows,
time bases), the map extent, legend handles and the fixed-margin layout.
"""

from __future__ import annotations

import os
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..errors import InvalidArgumentError
from ..results.table import robot_spec as _robot_spec  # noqa: F401  (re-exported for the panels)
from ..scenario.registry import error_unit, is_distance_task, kind_flag
from .decimate import decimate

if TYPE_CHECKING:  # pragma: no cover
    from ..results.store import SimulationResult

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes


#: figure formats written unless others are asked for (PDF on request)
DEFAULT_FORMATS = ("png",)
DPI = 110  # screen resolution; PDF (--formats png,pdf) for print


# Distinct, colour-blind-friendly-ish robot colours (tab10 without grey/red,
# red is reserved for the mean target).
_ROBOT_PALETTE = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b",
    "#e377c2", "#17becf", "#bcbd22", "#393b79", "#637939",
]
_SHARED_PALETTE = ["#000000", "#555555", "#8c2d04", "#7f7f00", "#004d40", "#4a148c"]
_LINESTYLES = ["-", "--", "-.", ":"]
_OBSTACLE_COLOR = "#4d4d4d"


def robot_colors(n: int) -> List[Any]:
    """One colour per robot, consistent across all figures and the animation."""
    if n <= len(_ROBOT_PALETTE):
        return _ROBOT_PALETTE[:n]
    from matplotlib import colormaps

    cmap = colormaps["turbo"]
    return [cmap(0.05 + 0.9 * i / max(n - 1, 1)) for i in range(n)]


def _line(ax: Axes, t: np.ndarray, y: np.ndarray, **kw: Any) -> Any:
    """``ax.plot(t, y, **kw)`` of a time series, envelope-decimated when long
    (every extremum and every one-step jump stays visible)."""
    return ax.plot(*decimate(t, y), **kw)


def _as_result(result_or_dir: Any) -> Tuple[SimulationResult, Optional[Path]]:
    from ..results.store import SimulationResult, load_result

    if isinstance(result_or_dir, SimulationResult):
        return result_or_dir, None
    if isinstance(result_or_dir, (str, os.PathLike)):
        return load_result(Path(result_or_dir)), Path(result_or_dir)
    raise InvalidArgumentError(
        f"expected a SimulationResult or a result directory, got {type(result_or_dir).__name__}"
    )


def _kind_unit(kind: str) -> str:
    return error_unit(kind)  # the kind's registry entry


# One colour per task (the same in every figure of a run), robots told apart by
# line style (and by panel where there is one panel per robot).
_TASK_PALETTE = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d",
]
_ROBOT_LINESTYLES = ["-", "--", "-.", ":", (0, (5, 1.5, 1, 1.5, 1, 1.5)), (0, (8, 2)), (0, (1, 3)),
                     (0, (3, 1, 1, 1, 1, 1))]
_PATH_COLOR = "0.15"


def task_colors(result: SimulationResult) -> Dict[str, Any]:
    """{task name: colour}: one colour per task, in the scenario's task order."""
    n = result.n_tasks
    if n <= len(_TASK_PALETTE):
        cols: List[Any] = list(_TASK_PALETTE[:n])
    else:
        from matplotlib import colormaps

        cmap = colormaps["turbo"]
        cols = [cmap(0.05 + 0.9 * i / max(n - 1, 1)) for i in range(n)]
    return dict(zip(result.task_names, cols))


def robot_linestyles(result: SimulationResult) -> Dict[str, Any]:
    """{robot name: line style} (cycling after eight robots)."""
    return {r: _ROBOT_LINESTYLES[i % len(_ROBOT_LINESTYLES)] for i, r in enumerate(result.robot_names)}


def _task_ls(result: SimulationResult, i: int) -> Any:
    robots = result.task_robots[i]
    return robot_linestyles(result)[robots[0]] if len(robots) == 1 else "-"


def _is_signed(result: SimulationResult, i: int) -> bool:
    return is_distance_task(result.task_kinds[i])


def _has_mean_task(result: SimulationResult) -> List[int]:
    return [i for i, k in enumerate(result.task_kinds) if kind_flag(k, "centroid")]


def _moving(track: np.ndarray) -> bool:
    finite = track[np.all(np.isfinite(track), axis=1)]
    return finite.shape[0] > 1 and float(np.max(np.ptp(finite, axis=0))) > 1e-9


def map_extent(result: SimulationResult, margin: float = 0.08) -> Tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) enclosing everything drawn on the map."""
    pts = [result.q.reshape(-1, 2)]
    pose_xy = result.pose[:, :, :2].reshape(-1, 2)
    pts.append(pose_xy)
    for o in range(len(result.obstacle_names)):
        c = result.obstacle_position[:, o, :]
        r = float(result.obstacle_safety[o])
        pts.append(c + [r, r])
        pts.append(c - [r, r])
    g = result.geometry
    for c in g.get("circles", []):
        cc, r = np.asarray(c["center"]), float(c["radius"])
        pts.append(np.array([cc + [r, r], cc - [r, r]]))
    for tg in g.get("targets", []):
        pts.append(np.asarray([tg["position"]]))
    if g.get("mean_target") is not None:
        pts.append(np.asarray([g["mean_target"]]))
    allp = np.concatenate([p for p in pts if p.size], axis=0)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if allp.size == 0:
        return -1.0, 1.0, -1.0, 1.0
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(float(np.max(hi - lo)), 0.5)
    pad = margin * span
    return lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad


def _scenario_task(result: SimulationResult, name: str) -> Dict[str, Any]:
    sc = result.scenario if isinstance(result.scenario, dict) else {}
    for t in sc.get("tasks", []) or []:
        if isinstance(t, dict) and t.get("name") == name:
            return t
    return {}


def switch_indices(result: SimulationResult, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """Sample indices where task i's activation starts to rise from 0 (switch-on
    starts) and where it gets back to 0 (fully off)."""
    a = result.activation[:, i] > 1e-9
    return np.nonzero(a[1:] & ~a[:-1])[0] + 1, np.nonzero(~a[1:] & a[:-1])[0] + 1


def rejoin_windows(result: SimulationResult, i: int) -> List[Tuple[float, float]]:
    """The fresh TBG windows [t, t + rejoin_time] of a task that gave way
    (``yield_to`` with ``rejoin_time``), as the controller used them (the
    result's ``gain_windows`` after the configured one)."""
    rec = result.tasks[i]
    used = rec.gain_windows
    if rec.tbg is not None and used and used[0] == rec.tbg:
        used = used[1:]
    return [(w.t0, w.tf) for w in used]


def tbg_windows(result: SimulationResult, i: int) -> List[Tuple[float, float]]:
    """Every prescribed-time window task i's gain used: its own [t0, tf], then
    the rejoin windows."""
    return [(w.t0, w.tf) for w in result.tasks[i].gain_windows]


def time_base(result: SimulationResult, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """ζ(t) and ζ̇(t) of TBG task i, window by window (the core's TBG gain)."""
    from ..gains import TBG

    t = result.t
    zeta, zeta_dot = np.zeros_like(t), np.zeros_like(t)
    windows = result.tasks[i].gain_windows
    for w, (t0, tf, _, d) in enumerate(windows):
        end = windows[w + 1].t0 if w + 1 < len(windows) else np.inf
        sel = (t >= (t0 if w else -np.inf)) & (t < end)
        g = TBG(t0=t0, tf=tf, alpha0=0.0, delta=d)
        zeta[sel] = g.zeta(t[sel])
        zeta_dot[sel] = g.zeta_dot(t[sel])
    return zeta, zeta_dot


def _legend_outside(ax: Axes, handles: Sequence[Any], title: Optional[str] = None, fontsize: float = 7.5) -> None:
    """A legend beside the axes (right), never over the data."""
    if handles:
        ax.legend(handles=list(handles), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=fontsize,
                  frameon=False, borderaxespad=0.0, title=title, title_fontsize=fontsize + 0.5,
                  alignment="left")


def _tf_handle() -> Line2D:
    return Line2D([], [], color="0.3", ls="--", lw=1.0, label="t_f (prescribed time), task colour")


def _residual_handle() -> Line2D:
    return Line2D([], [], color="0.3", ls=":", lw=1.4,
                  label="δ-residual ‖e(t₀)‖δ/(1+δ): reached at t_f\nexactly only by an undisturbed task")


def _rejoin_handle() -> Any:
    from matplotlib.patches import Patch

    return Patch(fc="0.5", alpha=0.18, label="rejoin window: fresh TBG\nafter giving way (rejoin_time)")




def _new_figure(size: Tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _title(result: SimulationResult) -> str:
    name = None
    if isinstance(result.scenario, dict):
        name = result.scenario.get("name")
    return f"{name}: " if name else ""


PLACED: "weakref.WeakSet[Figure]" = weakref.WeakSet()
"""Figures whose margins :func:`_place` set (saved as they are, not cropped)."""


def _place(fig: Figure, *, left: float = 0.95, right: float = 0.25, bottom: float = 0.6, top: float = 0.55,
           hspace: float = 0.35, wspace: float = 0.9) -> None:
    """Fixed margins in inches, widened on the right for the legends beside
    the axes (measured, so nothing is cut) and on the left for long labels."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]  # an Agg canvas (matplotlib types the base)
    w, h = fig.get_size_inches()
    extra = 0.0
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is not None and ax.get_visible():
            extra = max(extra, leg.get_window_extent(renderer).width / fig.dpi + 0.1)
    w_new = w + extra
    fig.set_size_inches(w_new, h)
    fig.subplots_adjust(left=left / w_new, right=1 - (right + extra) / w_new, bottom=bottom / h, top=1 - top / h,
                        hspace=hspace, wspace=wspace)
    PLACED.add(fig)
