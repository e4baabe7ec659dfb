"""Figures of a simulation result (the panels of the paper's figures).

``plot_result(result_or_dir, out_dir)`` writes, each as PNG (and in any
other format asked for, e.g. PDF), drawn in parallel worker processes:

``birdseye``     map: starts (squares), paths (one line style per robot),
                 final positions, obstacles with safety circles, circle tasks
                 and goal targets in their task's colour, where switching
                 tasks switch; for global tasks the formation as reached,
                 the centroid at several times and its target, and a caption
                 of what the tasks regulate
``velocities``   vx, vy of every robot vs time (one subplot per robot)
``wheels``       wheel speeds of the differential-drive robots against the
                 wheel limit (only when there are such robots)
``errors``       task errors vs time, per level: norms (log axis) with each
                 TBG task's t_f (dashed), δ-residual (dotted, after t_f) and
                 rejoin windows (shaded); distance tasks signed, e = d − d_s,
                 with the safety distance at zero (linear axis)
``activations``  activation of every task that is not constantly 1
``gains``        ζ(t), ζ̇(t) and α(t) of the TBG tasks (Fig. 1(c))
``overview``     birdseye + velocities + errors + activations in one figure
                 (as PNG: the mosaic of those four PNGs)

``plot_comparison(results, out_dir)`` compares several runs (a scenario and
its variants, one colour and line style per run): ``compare_birdseye``,
``compare_velocities``, ``compare_errors``, ``compare_activations``.

One colour per task, the same in every figure of a run; robots by line
style or by panel; legends beside the axes, never over the data.

Only matplotlib's object API is used (``Figure`` with an Agg canvas): no
pyplot state, works headless.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from ..errors import InvalidArgumentError
from ..scenario.registry import error_unit, is_distance_task, kind_flag
from .decimate import decimate

__all__ = ["plot_result", "plot_comparison", "robot_colors", "run_styles", "PANELS", "COMPARISON_PANELS"]

PANELS = ("birdseye", "velocities", "wheels", "errors", "activations", "gains", "overview")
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


def robot_colors(n: int) -> List[str]:
    """One colour per robot, consistent across all figures and the animation."""
    if n <= len(_ROBOT_PALETTE):
        return _ROBOT_PALETTE[:n]
    from matplotlib import colormaps

    cmap = colormaps["turbo"]
    return [cmap(0.05 + 0.9 * i / max(n - 1, 1)) for i in range(n)]


def _line(ax, t: np.ndarray, y: np.ndarray, **kw):
    """``ax.plot(t, y, **kw)`` of a time series, envelope-decimated when long
    (every extremum and every one-step jump stays visible)."""
    return ax.plot(*decimate(t, y), **kw)


def _as_result(result_or_dir: Any):
    from ..results.store import SimulationResult, load_result

    if isinstance(result_or_dir, SimulationResult):
        return result_or_dir, None
    if isinstance(result_or_dir, (str, os.PathLike)):
        return load_result(result_or_dir), Path(result_or_dir)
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


def task_colors(result) -> Dict[str, Any]:
    """{task name: colour}: one colour per task, in the scenario's task order."""
    n = result.n_tasks
    if n <= len(_TASK_PALETTE):
        cols = _TASK_PALETTE[:n]
    else:
        from matplotlib import colormaps

        cmap = colormaps["turbo"]
        cols = [cmap(0.05 + 0.9 * i / max(n - 1, 1)) for i in range(n)]
    return dict(zip(result.task_names, cols))


def robot_linestyles(result) -> Dict[str, Any]:
    """{robot name: line style} (cycling after eight robots)."""
    return {r: _ROBOT_LINESTYLES[i % len(_ROBOT_LINESTYLES)] for i, r in enumerate(result.robot_names)}


def _task_ls(result, i: int) -> Any:
    robots = result.task_robots[i]
    return robot_linestyles(result)[robots[0]] if len(robots) == 1 else "-"


def _is_signed(result, i: int) -> bool:
    return is_distance_task(result.task_kinds[i])


def _has_mean_task(result) -> List[int]:
    return [i for i, k in enumerate(result.task_kinds) if kind_flag(k, "centroid")]


def _moving(track: np.ndarray) -> bool:
    finite = track[np.all(np.isfinite(track), axis=1)]
    return finite.shape[0] > 1 and float(np.max(np.ptp(finite, axis=0))) > 1e-9


def map_extent(result, margin: float = 0.08) -> Tuple[float, float, float, float]:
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


def _scenario_task(result, name: str) -> Dict[str, Any]:
    sc = result.scenario if isinstance(result.scenario, dict) else {}
    for t in sc.get("tasks", []) or []:
        if isinstance(t, dict) and t.get("name") == name:
            return t
    return {}


def _robot_spec(result, name: str) -> Dict[str, Any]:
    sc = result.scenario if isinstance(result.scenario, dict) else {}
    for r in sc.get("robots", []) or []:
        if isinstance(r, dict) and r.get("name") == name:
            return r
    return {}


def switch_indices(result, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """Sample indices where task i's activation starts to rise from 0 (switch-on
    starts) and where it gets back to 0 (fully off)."""
    a = result.activation[:, i] > 1e-9
    return np.nonzero(a[1:] & ~a[:-1])[0] + 1, np.nonzero(~a[1:] & a[:-1])[0] + 1


def rejoin_windows(result, i: int) -> List[Tuple[float, float]]:
    """The fresh TBG windows [t, t + rejoin_time] of a task that gave way
    (``yield_to`` with ``rejoin_time``): each starts where the activation
    rises again after having fallen."""
    spec = _scenario_task(result, result.task_names[i])
    rt = spec.get("rejoin_time")
    if not rt:
        return []
    a = result.activation[:, i]
    da = np.diff(a)
    out: List[Tuple[float, float]] = []
    fell = False
    for k in range(1, len(da)):
        if da[k - 1] < -1e-12:
            fell = True
        if fell and da[k] > 1e-12 and da[k - 1] <= 1e-12:
            t0 = float(result.t[k])
            out.append((t0, t0 + float(rt)))
            fell = False
    return out


def tbg_windows(result, i: int) -> List[Tuple[float, float]]:
    """Every prescribed-time window of task i: its own [t0, tf], then the
    rejoin windows."""
    if not result.is_tbg(i):
        return []
    return [(float(result.tbg_t0[i]), float(result.tbg_tf[i]))] + rejoin_windows(result, i)


def time_base(result, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """ζ(t) and ζ̇(t) of TBG task i, window by window (the core's TBG gain)."""
    from ..gains import TBG

    t = result.t
    zeta, zeta_dot = np.zeros_like(t), np.zeros_like(t)
    windows = tbg_windows(result, i)
    d = result.delta[i] if result.delta[i] is not None else 0.01
    for w, (t0, tf) in enumerate(windows):
        end = windows[w + 1][0] if w + 1 < len(windows) else np.inf
        sel = (t >= (t0 if w else -np.inf)) & (t < end)
        g = TBG(t0=t0, tf=tf, alpha0=0.0, delta=d)
        zeta[sel] = g.zeta(t[sel])
        zeta_dot[sel] = g.zeta_dot(t[sel])
    return zeta, zeta_dot


def _legend_outside(ax, handles: Sequence[Any], title: Optional[str] = None, fontsize: float = 7.5) -> None:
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


# ----------------------------------------------------------------------------
# panels (each draws into given axes)
# ----------------------------------------------------------------------------


def _regulated_caption(result) -> str:
    """What the global tasks regulate, with their final errors (Exp 2): the
    tasks fix only that many coordinates, so no particular polygon is reached."""
    glob = [i for i in range(result.n_tasks) if len(result.task_robots[i]) > 1
            and not _is_signed(result, i)]
    if not glob:
        return ""
    parts, dims = [], 0
    for i in glob:
        m = result.task_error[result.task_names[i]].shape[1]
        dims += m
        e = float(result.error_norm(result.task_names[i])[-1])
        parts.append(f"{result.task_names[i]} ({result.task_kinds[i]}, {m} eq., final ‖e‖ = {e:.2g} "
                     f"{_kind_unit(result.task_kinds[i])})")
    members = {r for i in glob for r in result.task_robots[i]}
    return (f"regulated: {'; '.join(parts)}.\nThese fix {dims} of the {2 * len(members)} coordinates of "
            f"{len(members)} robots: the formation drawn is the one reached, not a prescribed polygon.")


def draw_birdseye(ax, result, *, legend: bool = True, label_robots: bool = True) -> None:
    colors = task_colors(result)
    styles = robot_linestyles(result)
    g = result.geometry
    handles: List[Any] = []

    # formation circles (each once, from the kinds' geometry): in the colour of their task, neutral if shared
    for c in g.get("circles", []):
        names = [n for n in c.get("tasks", []) if n in colors]
        col = colors[names[0]] if len(names) == 1 else "0.35"
        r = float(c["radius"])
        ax.add_patch(Circle((float(c["center"][0]), float(c["center"][1])), r, fill=False, color=col, lw=1.3,
                            zorder=1))
        handles.append(Line2D([], [], color=col, lw=1.3,
                              label=f"formation circle r = {r:g} m" + (f" ({', '.join(names)})" if names else "")))

    # obstacles with their safety distance
    for o, name in enumerate(result.obstacle_names):
        track = result.obstacle_position[:, o, :]
        ds = float(result.obstacle_safety[o])
        if _moving(track):
            ax.plot(track[:, 0], track[:, 1], ls=":", color=_OBSTACLE_COLOR, lw=1.2, zorder=2)
        pos = track[-1]
        ax.add_patch(Circle(pos, ds, fill=True, fc=_OBSTACLE_COLOR, alpha=0.07, lw=0, zorder=1))
        ax.add_patch(Circle(pos, ds, fill=False, ls="--", color=_OBSTACLE_COLOR, lw=1.2, zorder=2))
        ax.plot(pos[0], pos[1], marker="X", color=_OBSTACLE_COLOR, ms=9, ls="none", zorder=3)
        ax.annotate(name, pos, xytext=(6, 6), textcoords="offset points", fontsize=8, color=_OBSTACLE_COLOR)
    if result.obstacle_names:
        handles.append(Line2D([], [], ls="none", marker="X", color=_OBSTACLE_COLOR, ms=8, label="obstacle"))
        handles.append(Line2D([], [], ls="--", color=_OBSTACLE_COLOR, label="safety distance d_s"))
        if any(_moving(result.obstacle_position[:, o, :]) for o in range(len(result.obstacle_names))):
            handles.append(Line2D([], [], ls=":", color=_OBSTACLE_COLOR, label="obstacle path"))

    # targets (from the kinds' geometry) in their task's colour
    for tg in g.get("targets", []):
        name = tg.get("task", "")
        c = colors.get(name, "0.35")
        p = tg["position"]
        ax.plot(p[0], p[1], "o", ms=13, mfc="none", mec=c, mew=2.2, zorder=4)
        handles.append(Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec=c, mew=2.0,
                              label=f"target of {name or tg['robot']}"))

    # paths: one line style per robot
    for i, name in enumerate(result.robot_names):
        path = result.q[:, i, :]
        (line,) = ax.plot(path[:, 0], path[:, 1], color=_PATH_COLOR, ls=styles[name], lw=1.5, zorder=5,
                          label=f"{name} path")
        handles.insert(i, line)
        ax.plot(path[0, 0], path[0, 1], "s", ms=8, color="0.8", mec="k", mew=0.8, zorder=6)
        ax.plot(path[-1, 0], path[-1, 1], "o", ms=6, color=_PATH_COLOR, mec="w", mew=0.8, zorder=6)
        if label_robots:
            ax.annotate(name, path[0], xytext=(-4, 7), textcoords="offset points", fontsize=9,
                        color="k", fontweight="bold", ha="right")
    handles.append(Line2D([], [], ls="none", marker="s", ms=8, color="0.8", mec="k", label="start"))
    handles.append(Line2D([], [], ls="none", marker="o", ms=6, color=_PATH_COLOR, mec="w", label="final position"))

    # where state-triggered / giving-way tasks switch (the H1..H4 of Fig. 3)
    any_switch = False
    for i in range(result.n_tasks):
        if not is_distance_task(result.task_kinds[i]) and not _scenario_task(result, result.task_names[i]).get(
                "yield_to"):
            continue
        on, off = switch_indices(result, i)
        c = colors[result.task_names[i]]
        for ks, filled in ((on, True), (off, False)):
            for k in ks:
                if k == 0:
                    continue
                for rname in result.task_robots[i]:
                    j = result.robot_names.index(rname)
                    ax.plot(result.q[k, j, 0], result.q[k, j, 1], marker="D", ms=6, ls="none", zorder=8,
                            mfc=c if filled else "w", mec=c, mew=1.3)
                    any_switch = True
    if any_switch:
        handles.append(Line2D([], [], ls="none", marker="D", ms=6, color="0.4",
                              label="a switching task starts to rise\n(marker in the task's colour)"))
        handles.append(Line2D([], [], ls="none", marker="D", ms=6, mfc="w", mec="0.4", mew=1.3,
                              label="... and is fully off again"))

    # global tasks: the formation as reached, the centroid over time, its target
    means = _has_mean_task(result)
    glob = [i for i in range(result.n_tasks) if len(result.task_robots[i]) > 1 and not _is_signed(result, i)]
    if glob:
        members = sorted({result.robot_names.index(r) for i in glob for r in result.task_robots[i]})
        final = result.q[-1, members, :]
        ax.plot(final[:, 0], final[:, 1], "o", ms=15, mfc="none", mec="k", mew=2.2, zorder=7)
        handles.append(Line2D([], [], ls="none", marker="o", ms=11, mfc="none", mec="k", mew=2.0,
                              label="formation reached (final positions)"))
    if g.get("mean_target") is not None:
        m = g["mean_target"]
        c = colors[result.task_names[means[0]]] if means else "red"
        ax.plot(m[0], m[1], "^", ms=14, color=c, mec="k", zorder=9)
        handles.append(Line2D([], [], ls="none", marker="^", ms=10, color=c, mec="k",
                              label="centroid target" + (f" ({result.task_names[means[0]]})" if means else "")))
    if means:
        members = [result.robot_names.index(r) for r in result.task_robots[means[0]]]
        cen = result.q[:, members, :].mean(axis=1)
        ks = np.unique(np.linspace(0, result.n_samples - 1, 7).round().astype(int))
        ax.plot(cen[:, 0], cen[:, 1], color="k", lw=0.8, ls=":", zorder=6)
        ax.plot(cen[ks, 0], cen[ks, 1], "^", ms=8, color="k", zorder=8)
        for k in ks[[0, -1]]:
            ax.annotate(f"{result.t[k]:.3g} s", cen[k], xytext=(5, -11), textcoords="offset points", fontsize=7)
        handles.append(Line2D([], [], ls=":", lw=0.8, marker="^", ms=7, color="k",
                              label=f"centroid at {len(ks)} times"))

    xmin, xmax, ymin, ymax = map_extent(result)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if legend:
        _legend_outside(ax, handles, fontsize=7.5)


def _mark_tf(ax, result, label: bool = False) -> None:
    """Light vertical lines at each TBG tf (context for time plots)."""
    for tf in sorted({tf for tf in result.tbg_tf if tf is not None}):
        if result.t[0] <= tf <= result.t[-1]:
            ax.axvline(tf, color="0.75", lw=0.8, ls="--", zorder=0)


_VX_COLOR, _VY_COLOR = "k", "#1f5fbf"


def draw_velocity(ax, result, i: int, *, show_xlabel: bool = True, legend: bool = True) -> None:
    _line(ax, result.t, result.qdot[:, i, 0], color=_VX_COLOR, lw=1.4)
    _line(ax, result.t, result.qdot[:, i, 1], color=_VY_COLOR, lw=1.4)
    ax.axhline(0, color="0.6", lw=0.6)
    _mark_tf(ax, result)
    ax.set_ylabel(f"{result.robot_names[i]}\nvelocity [m/s]")
    ax.grid(True, alpha=0.3)
    if legend:
        _legend_outside(ax, [Line2D([], [], color=_VX_COLOR, lw=1.4, label="v_x"),
                             Line2D([], [], color=_VY_COLOR, lw=1.4, label="v_y"),
                             Line2D([], [], color="0.75", lw=0.8, ls="--", label="t_f of a TBG task")])
    if show_xlabel:
        ax.set_xlabel("time [s]")


def draw_velocity_component(ax, result, comp: int) -> None:
    styles = robot_linestyles(result)
    for i, name in enumerate(result.robot_names):
        _line(ax, result.t, result.qdot[:, i, comp], color=(_VX_COLOR, _VY_COLOR)[comp], ls=styles[name],
              lw=1.2, label=name)
    ax.axhline(0, color="0.6", lw=0.6)
    _mark_tf(ax, result)
    ax.set_ylabel(f"v_{'xy'[comp]} [m/s]")
    ax.grid(True, alpha=0.3)


def _error_curve(result, i: int) -> np.ndarray:
    """‖e‖ of task i (signed e = d − d_s for distance tasks), NaN while the task is off."""
    if _is_signed(result, i):
        y = np.array(result.task_error[result.task_names[i]][:, 0], dtype=float)
    else:
        y = result.error_norm(result.task_names[i]).copy()
    y[result.activation[:, i] <= 0] = np.nan
    return y


def _task_label(result, i: int, with_level: bool = False) -> str:
    name = result.task_names[i]
    label = f"L{result.task_levels[i]} {name}" if with_level else name
    label += f" [{_kind_unit(result.task_kinds[i])}]"
    if result.is_tbg(i):
        s = result.summary["tasks"][name]
        ratio = s.get("error_at_tf_over_residual")
        if ratio is not None:
            label += f", ‖e(t_f)‖ = {ratio:.2g}× residual"
    return label


def draw_errors(ax, result, indices: Sequence[int], *, log: bool, label_level: bool = False,
                markers: bool = True, legend: bool = True) -> List[Any]:
    """Task errors: norms (log axis if ``log``) or, for distance tasks, the
    signed e = d − d_s with the safety distance at zero (linear axis). Returns
    the legend handles (drawn beside the axes when ``legend``)."""
    colors = task_colors(result)
    signed = any(_is_signed(result, i) for i in indices)
    handles: List[Any] = []
    any_tbg = any_rejoin = False
    for i in indices:
        c, ls = colors[result.task_names[i]], _task_ls(result, i)
        y = _error_curve(result, i)
        if log and not signed:
            y = np.where(y > 0, y, np.nan)
        (line,) = _line(ax, result.t, y, color=c, ls=ls, lw=1.6, label=_task_label(result, i, label_level))
        handles.append(line)
        if markers and result.is_tbg(i):
            any_tbg = True
            tf = result.tbg_tf[i]
            if result.t[0] <= tf <= result.t[-1]:
                ax.axvline(tf, color=c, ls="--", lw=1.0, alpha=0.8)
            res = result.tbg_residual(i)
            if res is not None and (res > 0 or not log):
                ax.hlines(res, min(tf, float(result.t[-1])), result.t[-1], colors=[c], linestyles=":", lw=1.4)
            for a, b in rejoin_windows(result, i):
                any_rejoin = True
                ax.axvspan(a, min(b, float(result.t[-1])), color=c, alpha=0.12, lw=0)
    if signed:
        ax.axhline(0.0, color=_OBSTACLE_COLOR, ls="--", lw=1.0)
        handles.append(Line2D([], [], color=_OBSTACLE_COLOR, ls="--", lw=1.0,
                              label="safety distance (e = 0);\nbelow: inside it"))
        ax.set_ylabel("e = d − d_s [m]")
    else:
        if log:
            _log_axis(ax)
            _limit_decades(ax, result, indices)
        ax.set_ylabel("‖e‖")
    ax.grid(True, alpha=0.3, which="major")
    if any_tbg:
        handles += [_tf_handle(), _residual_handle()]
    if any_rejoin:
        handles.append(_rejoin_handle())
    if legend:
        _legend_outside(ax, handles)
    return handles


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _pow10_label(value: float, _pos: Any = None) -> str:
    if not value > 0:
        return ""
    exponent = math.log10(value)
    if abs(exponent - round(exponent)) > 1e-9:
        return ""
    return "10" + str(int(round(exponent))).translate(_SUPERSCRIPT)


def _log_axis(ax) -> None:
    """A logarithmic y axis with plain-text decade labels and no minor ticks
    (math-text tick labels and minor ticks cost more to draw than the data)."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(_pow10_label))
    ax.yaxis.set_minor_locator(NullLocator())


def _limit_decades(ax, result, indices: Sequence[int], decades: float = 7.0) -> None:
    """Keep a log axis readable: numerically-zero errors (1e-15) would
    otherwise squash the interesting range (start error down to residual)."""
    tops = [np.nanmax(_error_curve(result, i)) for i in indices if np.any(np.isfinite(_error_curve(result, i)))]
    tops = [v for v in tops if v > 0]
    if not tops:
        return
    top = max(tops)
    lo, hi = ax.get_ylim()
    floor = top * 10.0 ** (-decades)
    if lo < floor:
        ax.set_ylim(floor, hi)


def _transitioning(result) -> List[int]:
    a = result.activation
    return [i for i in range(result.n_tasks) if np.any(np.abs(a[:, i] - 1.0) > 1e-12)]


def _note(ax, note: str) -> None:
    ax.text(0.5, 0.5, note, transform=ax.transAxes, ha="center", va="center", color="0.4")


def draw_activations(ax, result, *, legend: bool = True) -> List[Any]:
    colors = task_colors(result)
    idx = _transitioning(result)
    handles = []
    for i in idx:
        (line,) = _line(ax, result.t, result.activation[:, i], color=colors[result.task_names[i]],
                        ls=_task_ls(result, i), lw=1.6, label=f"L{result.task_levels[i]} {result.task_names[i]}")
        handles.append(line)
    ax.set_ylim(-0.05, 1.08)
    ax.set_ylabel("activation a_k")
    ax.grid(True, alpha=0.3)
    if not idx:
        _note(ax, "every task fully active throughout")
    elif legend:
        _legend_outside(ax, handles)
    return handles


def draw_gains(axes, result) -> None:
    """Fig. 1(c): ζ(t), ζ̇(t) and α(t) of each TBG task, one row each."""
    ax_z, ax_zd, ax_a = axes
    colors = task_colors(result)
    idx = [i for i in range(result.n_tasks) if result.is_tbg(i)]
    handles: List[Any] = []
    any_rejoin = False
    for i in idx:
        c, ls = colors[result.task_names[i]], _task_ls(result, i)
        zeta, zeta_dot = time_base(result, i)
        _line(ax_z, result.t, zeta, color=c, ls=ls, lw=1.5)
        _line(ax_zd, result.t, zeta_dot, color=c, ls=ls, lw=1.5)
        (line,) = _line(ax_a, result.t, result.gain[:, i], color=c, ls=ls, lw=1.5,
                        label=f"L{result.task_levels[i]} {result.task_names[i]} "
                              f"(t₀ = {result.tbg_t0[i]:g} s, t_f = {result.tbg_tf[i]:g} s)")
        handles.append(line)
        for ax in axes:
            tf = result.tbg_tf[i]
            if result.t[0] <= tf <= result.t[-1]:
                ax.axvline(tf, color=c, ls="--", lw=1.0, alpha=0.8)
            for a, b in rejoin_windows(result, i):
                any_rejoin = True
                ax.axvspan(a, min(b, float(result.t[-1])), color=c, alpha=0.12, lw=0)
    ax_z.set_ylabel("time base ζ(t)")
    ax_zd.set_ylabel("ζ̇(t) [1/s]")
    ax_a.set_ylabel("gain α(t) [1/s]\n(as applied)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if not idx:
        _note(ax_a, "no task has a prescribed-time (TBG) gain")
        return
    handles.append(_tf_handle())
    if any_rejoin:
        handles.append(_rejoin_handle())
    _legend_outside(ax_z, handles)


def wheel_speed_series(result) -> Dict[str, Dict[str, np.ndarray]]:
    """Per differential-drive robot: ``right``/``left`` wheel speeds [m/s]
    as driven (saturated) and as demanded (``right_demand``/``left_demand``),
    and ``limit`` (None without one), from the commanded velocity of the
    controlled point and the heading (the core's input-output linearization)."""
    from .._core import RobotParams, wheel_speeds

    out: Dict[str, Dict[str, np.ndarray]] = {}
    for j, name in enumerate(result.robot_names):
        spec = _robot_spec(result, name)
        if spec.get("model") != "unicycle":
            continue
        kw = dict(lookahead=float(spec.get("lookahead", 0.1)),
                  axle_length=float(spec.get("axle_length") or 0.258),
                  wheel_diameter=float(spec.get("wheel_diameter") or 0.078))
        limit = spec.get("max_wheel_speed")
        sat = RobotParams("unicycle", max_wheel_speed=limit, **kw)
        free = RobotParams("unicycle", **kw)
        theta = result.pose[:, j, 2]
        u = result.qdot[:, j, :]
        ws = np.array([wheel_speeds(sat, float(th), uu) for th, uu in zip(theta, u)])
        wd = np.array([wheel_speeds(free, float(th), uu) for th, uu in zip(theta, u)])
        out[name] = {"right": ws[:, 0], "left": ws[:, 1], "right_demand": wd[:, 0], "left_demand": wd[:, 1],
                     "limit": None if limit is None else float(limit)}
    return out


def draw_wheels(ax, result, name: str, series: Dict[str, np.ndarray], *, legend: bool = True) -> None:
    _line(ax, result.t, series["right"], color="#b2182b", lw=1.4)
    _line(ax, result.t, series["left"], color="#2166ac", lw=1.4)
    handles = [Line2D([], [], color="#b2182b", lw=1.4, label="right wheel v_R"),
               Line2D([], [], color="#2166ac", lw=1.4, label="left wheel v_L")]
    over = series["limit"] is not None and (
        np.nanmax(np.abs(series["right_demand"])) > series["limit"] * (1 + 1e-9)
        or np.nanmax(np.abs(series["left_demand"])) > series["limit"] * (1 + 1e-9))
    if over:
        _line(ax, result.t, series["right_demand"], color="#b2182b", lw=0.8, ls=":")
        _line(ax, result.t, series["left_demand"], color="#2166ac", lw=0.8, ls=":")
        handles.append(Line2D([], [], color="0.3", lw=0.8, ls=":", label="demanded, before saturation"))
    if series["limit"] is not None:
        for s in (1, -1):
            ax.axhline(s * series["limit"], color="0.25", ls="-.", lw=1.0)
        handles.append(Line2D([], [], color="0.25", ls="-.", lw=1.0,
                              label=f"wheel limit ±{series['limit']:g} m/s"))
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_ylabel(f"{name}\nwheel speed [m/s]")
    ax.grid(True, alpha=0.3)
    if legend:
        _legend_outside(ax, handles)


# ----------------------------------------------------------------------------
# figures (fixed margins in inches: one layout-free draw per file)
# ----------------------------------------------------------------------------


def _new_figure(size: Tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _title(result) -> str:
    name = None
    if isinstance(result.scenario, dict):
        name = result.scenario.get("name")
    return f"{name}: " if name else ""


def _place(fig: Figure, *, left: float = 0.95, right: float = 0.25, bottom: float = 0.6, top: float = 0.55,
           hspace: float = 0.35, wspace: float = 0.9) -> None:
    """Fixed margins in inches, widened on the right for the legends beside
    the axes (measured, so nothing is cut) and on the left for long labels."""
    renderer = fig.canvas.get_renderer()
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
    fig._teamstack_placed = True


def fig_birdseye(result) -> Figure:
    caption = _regulated_caption(result)
    fig = _new_figure((7.0, 6.5 + (0.5 if caption else 0.0)))
    ax = fig.add_subplot(1, 1, 1)
    draw_birdseye(ax, result)
    ax.set_title(f"{_title(result)}bird's-eye view")
    if caption:
        fig.text(0.01, 0.01, caption, fontsize=7.5, va="bottom", ha="left", color="0.2")
    _place(fig, left=0.8, bottom=0.6 + (0.5 if caption else 0.0))
    return fig


def fig_velocities(result) -> Figure:
    n = result.n_robots
    fig = _new_figure((8.0, max(1.9 * n + 1.0, 3.5)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        draw_velocity(ax, result, i, show_xlabel=(i == n - 1), legend=(i == 0))
    axes[0].set_title(f"{_title(result)}commanded velocities of the controlled points")
    _place(fig, hspace=0.15)
    return fig


def fig_wheels(result) -> Figure:
    series = wheel_speed_series(result)
    n = max(len(series), 1)
    fig = _new_figure((8.0, max(1.9 * n + 1.0, 3.5)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    if not series:
        _note(axes[0], "no differential-drive robot")
    for k, (ax, (name, s)) in enumerate(zip(axes, series.items())):
        draw_wheels(ax, result, name, s, legend=(k == 0))
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"{_title(result)}wheel speeds against the wheel limit")
    _place(fig, hspace=0.15)
    return fig


def _error_rows(result) -> List[Tuple[int, bool, List[int]]]:
    """(level, signed, task indices): per level, the distance tasks (signed)
    and the other tasks (norms) on separate axes."""
    rows = []
    for level in result.levels:
        idx = [i for i, lv in enumerate(result.task_levels) if lv == level]
        for signed in (True, False):
            sel = [i for i in idx if _is_signed(result, i) == signed]
            if sel:
                rows.append((level, signed, sel))
    return rows


def fig_errors(result, log: bool) -> Figure:
    rows = _error_rows(result)
    n = max(len(rows), 1)
    fig = _new_figure((8.0, max(2.2 * n + 1.0, 3.5)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    if not rows:
        _note(axes[0], "no tasks")
    for ax, (level, signed, idx) in zip(axes, rows):
        draw_errors(ax, result, idx, log=log)
        ax.set_ylabel(f"level {level}\n" + ("e = d − d_s [m]" if signed else "‖e‖"))
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"{_title(result)}task errors (while the task is active)")
    _place(fig, hspace=0.2)
    return fig


def fig_activations(result) -> Figure:
    fig = _new_figure((8.0, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    draw_activations(ax, result)
    ax.set_xlabel("time [s]")
    ax.set_title(f"{_title(result)}task activations (tasks not constantly active)")
    _place(fig)
    return fig


def fig_gains(result) -> Figure:
    fig = _new_figure((8.0, 6.4))
    axes = fig.subplots(3, 1, sharex=True, squeeze=True)
    draw_gains(axes, result)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"{_title(result)}TBG functions: ζ(t), ζ̇(t), α(t)")
    _place(fig, hspace=0.15)
    return fig


def fig_overview(result, log: bool) -> Figure:
    fig = _new_figure((15.0, 8.5))
    gs = fig.add_gridspec(2, 3, width_ratios=[1.3, 1.0, 1.0])
    ax_map = fig.add_subplot(gs[:, 0])
    draw_birdseye(ax_map, result, legend=False)
    ax_map.set_title("bird's-eye view")
    ax_vx = fig.add_subplot(gs[0, 1])
    ax_vy = fig.add_subplot(gs[1, 1], sharex=ax_vx)
    draw_velocity_component(ax_vx, result, 0)
    draw_velocity_component(ax_vy, result, 1)
    ax_vx.set_title("commanded velocities")
    ax_vy.set_xlabel("time [s]")
    ax_err = fig.add_subplot(gs[0, 2], sharex=ax_vx)
    norm_idx = [i for i in range(result.n_tasks) if not _is_signed(result, i)]
    draw_errors(ax_err, result, norm_idx, log=log, legend=False)
    ax_err.set_title("task error norms (distance tasks: see errors.png)" if len(norm_idx) < result.n_tasks
                     else "task error norms")
    ax_act = fig.add_subplot(gs[1, 2], sharex=ax_vx)
    draw_activations(ax_act, result, legend=False)
    ax_act.set_title("task activations")
    ax_act.set_xlabel("time [s]")
    # one legend for the whole figure, beside it: robots (line styles), tasks (colours)
    styles = robot_linestyles(result)
    colors = task_colors(result)
    handles = [Line2D([], [], color=_PATH_COLOR, ls=styles[r], lw=1.4, label=f"{r} (line style)")
               for r in result.robot_names]
    handles += [Line2D([], [], color=colors[n], lw=2.5, label=f"L{lv} {n}")
                for n, lv in zip(result.task_names, result.task_levels)]
    if any(result.is_tbg(i) for i in range(result.n_tasks)):
        handles += [_tf_handle(), _residual_handle()]
    _legend_outside(ax_act, handles, title="robots and tasks")
    leg = ax_act.get_legend()
    if leg is not None:
        leg.set_bbox_to_anchor((1.04, 2.2))
    fig.suptitle(f"{_title(result)}overview" if _title(result) else "Overview", fontsize=13)
    _place(fig, left=0.8, top=0.8, hspace=0.3, wspace=0.35)
    return fig


# ----------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------


def _save(fig: Figure, path: Path, fmt: str) -> None:
    """Save into a staging directory (the commit makes the set of figures appear).

    The figures of a run set their own margins (_place), so one draw per
    file; the comparison figures are cropped to what they draw."""
    if getattr(fig, "_teamstack_placed", False):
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


def _has_unicycle(result) -> bool:
    return any(_robot_spec(result, r).get("model") == "unicycle" for r in result.robot_names)


def plot_result(
    result_or_dir: Any,
    out_dir: Optional[Union[str, os.PathLike]] = None,
    formats: Sequence[str] = DEFAULT_FORMATS,
    *,
    log_errors: bool = True,
    panels: Sequence[str] = PANELS,
    force: bool = False,
    jobs: Optional[int] = None,
) -> List[Path]:
    """Write the figures of a result and return the written paths.

    Parameters
    ----------
    result_or_dir : SimulationResult or path
        A result, or a directory written by ``SimulationResult.save``.
    out_dir : path, optional
        Where to write; defaults to the result directory (required when a
        ``SimulationResult`` object is given). Created if missing.
    formats : sequence of str
        File formats, e.g. ``("png", "pdf")``; any format matplotlib writes
        (default: PNG only).
    log_errors : bool
        Logarithmic y axis for the error norms (shows the δ-residual).
    panels : sequence of str
        Subset of ``PANELS`` to write.
    force : bool
        Also write into a non-empty directory that teamstack did not write
        (next to the files there; a user's file is never replaced).
    jobs : int, optional
        Worker processes drawing the figures (default: one per idle CPU,
        :func:`default_jobs`; 1 draws in this process).
    """
    result, src_dir = _as_result(result_or_dir)
    if out_dir is None:
        if src_dir is None:
            raise InvalidArgumentError("plot_result: out_dir is required when a SimulationResult is given")
        out_dir = src_dir
    formats = _check_formats(formats, "plot_result")
    for p in panels:
        if p not in PANELS:
            raise InvalidArgumentError(f"unknown panel {p!r}; valid panels: {', '.join(PANELS)}")
    if panels is PANELS and not _has_unicycle(result):
        panels = tuple(p for p in panels if p != "wheels")  # only for differential-drive robots

    builders = {
        "birdseye": lambda: fig_birdseye(result),
        "velocities": lambda: fig_velocities(result),
        "wheels": lambda: fig_wheels(result),
        "errors": lambda: fig_errors(result, log_errors),
        "activations": lambda: fig_activations(result),
        "gains": lambda: fig_gains(result),
        "overview": lambda: fig_overview(result, log_errors),
    }
    # The overview PNG is the mosaic of the PNGs of its four panels when those
    # are written too (the same pictures, without drawing them twice).
    mosaic = "overview" in panels and "png" in formats and all(p in panels for p in _OVERVIEW_TILES)
    drawn = [p for p in panels if not (mosaic and p == "overview")]

    def finish(stage: Path) -> List[str]:
        if not mosaic:
            return []
        others = [f for f in formats if f != "png"]
        names = [p.name for p in _draw_figures(builders, ["overview"], stage, others, 1)] if others else []
        return names + [_write_mosaic(stage, "overview").name]

    written = _write_figures(builders, drawn, out_dir, formats, force, jobs, finish)
    order = {p: k for k, p in enumerate(panels)}
    return sorted(written, key=lambda path: (order.get(path.stem, len(order)), path.suffix))


_OVERVIEW_TILES = (("birdseye", "velocities"), ("errors", "activations"))
_OVERVIEW_TILES = tuple(p for row in _OVERVIEW_TILES for p in row)


def _write_mosaic(out: Path, name: str) -> Path:
    """``out/<name>.png``: the PNGs of the overview's panels, two by two."""
    from PIL import Image

    tiles = [Image.open(out / f"{p}.png").convert("RGB") for p in _OVERVIEW_TILES]
    w = [max(tiles[0].width, tiles[2].width), max(tiles[1].width, tiles[3].width)]
    h = [max(tiles[0].height, tiles[1].height), max(tiles[2].height, tiles[3].height)]
    canvas = Image.new("RGB", (w[0] + w[1], h[0] + h[1]), "white")
    for k, tile in enumerate(tiles):
        canvas.paste(tile, (0 if k % 2 == 0 else w[0], 0 if k < 2 else h[0]))
    path = out / f"{name}.png"
    canvas.save(path, format="png")
    return path


# ----------------------------------------------------------------------------
# comparison of several runs (a scenario and its variants)
# ----------------------------------------------------------------------------

COMPARISON_PANELS = ("compare_birdseye", "compare_velocities", "compare_errors", "compare_activations")

# One colour per run; the first run (the base) is black. Line styles and
# widths also differ so that runs that coincide (the same path until the
# obstacle) stay distinguishable.
_RUN_PALETTE = ["#000000", "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
                "#17becf", "#8c564b", "#e377c2", "#bcbd22"]
_RUN_LINESTYLES = ["-", "--", "-.", (0, (1, 1.2)), (0, (5, 1.5, 1, 1.5, 1, 1.5)), (0, (8, 2))]


def run_styles(n: int) -> List[Dict[str, Any]]:
    """Matplotlib line keywords (color, ls, lw) of ``n`` runs, base first."""
    out = []
    for k in range(n):
        color = _RUN_PALETTE[k] if k < len(_RUN_PALETTE) else robot_colors(n)[k]
        out.append({"color": color, "ls": _RUN_LINESTYLES[k % len(_RUN_LINESTYLES)],
                    "lw": max(2.6 - 0.35 * k, 1.2)})
    return out


def _scenario_title(runs: Dict[str, Any]) -> str:
    first = next(iter(runs.values()))
    name = first.scenario.get("name") if isinstance(first.scenario, dict) else None
    return f"{str(name).split('/')[0]}: " if name else ""


def _switches(result, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """Sample indices where task i leaves 0 (switch-on starts) and gets back to 0."""
    a = result.activation[:, i] > 1e-9
    return np.nonzero(a[1:] & ~a[:-1])[0] + 1, np.nonzero(~a[1:] & a[:-1])[0] + 1


def _same_track(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, atol=1e-9, equal_nan=True))


def draw_comparison_birdseye(ax, runs: Dict[str, Any]) -> None:
    """Paths of every robot in every run (one style per run) on one map."""
    names = list(runs)
    styles = run_styles(len(names))
    results = list(runs.values())
    first = results[0]
    handles: List[Any] = []

    # geometry (union over the runs): formation circles, formations, targets
    circles, targets = [], []
    for r in results:
        for c in r.geometry.get("circles", []):
            if c not in circles:
                circles.append(c)
        for tg in r.geometry.get("targets", []):
            key = (tg["robot"], tuple(tg["position"]))
            if key not in targets:
                targets.append(key)
    for c in circles:
        ax.add_patch(Circle(c["center"], c["radius"], fill=False, color="0.55", lw=1.0, zorder=1))
    if circles:
        handles.append(Line2D([], [], color="0.55", lw=1.0, label="formation circle"))
    for f in first.geometry.get("formation", []):
        ax.add_patch(Circle(f["center"], f["radius"], fill=False, color="0.6", lw=0.8, ls=":", zorder=1))
    if first.geometry.get("mean_target") is not None:
        m = first.geometry["mean_target"]
        ax.plot(m[0], m[1], "^", ms=12, color="red", mec="k", zorder=8)
        handles.append(Line2D([], [], ls="none", marker="^", ms=10, color="red", mec="k", label="mean target"))
    for _, p in targets:
        ax.plot(p[0], p[1], "o", ms=14, mfc="none", mec="0.25", mew=2.0, zorder=4)
    if targets:
        handles.append(Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec="0.25", mew=2.0,
                              label="target"))

    # obstacles: drawn once when every run has the same one, else per run
    drawn: List[Tuple[str, np.ndarray, float]] = []
    for k, r in enumerate(results):
        for o, oname in enumerate(r.obstacle_names):
            track, ds = r.obstacle_position[:, o, :], float(r.obstacle_safety[o])
            if any(n == oname and d == ds and _same_track(t, track) for n, t, d in drawn):
                continue
            shared = all(oname in s.obstacle_names and _same_track(
                s.obstacle_position[:, s.obstacle_names.index(oname), :], track) for s in results)
            color = _OBSTACLE_COLOR if shared else styles[k]["color"]
            drawn.append((oname, track, ds))
            if _moving(track):
                ax.plot(track[:, 0], track[:, 1], ls=":", color=color, lw=1.2, zorder=2)
            pos = track[-1]
            ax.add_patch(Circle(pos, ds, fill=True, fc=color, alpha=0.08, lw=0, zorder=1))
            ax.add_patch(Circle(pos, ds, fill=False, ls="--", color=color, lw=1.3, zorder=2))
            ax.plot(pos[0], pos[1], marker="X", color=color, ms=9, ls="none", zorder=3)
            label = oname if shared else f"{oname} ({names[k]})"
            ax.annotate(label, pos, xytext=(6, 6), textcoords="offset points", fontsize=8, color=color)
    if drawn:
        handles.append(Line2D([], [], ls="none", marker="X", color=_OBSTACLE_COLOR, ms=8, label="obstacle"))
        handles.append(Line2D([], [], ls="--", color=_OBSTACLE_COLOR, label="safety distance"))

    # robot starts (once per distinct start) and names
    starts: List[Tuple[str, np.ndarray]] = []
    for r in results:
        for i, rname in enumerate(r.robot_names):
            p0 = r.q[0, i, :]
            if not any(n == rname and np.allclose(p, p0) for n, p in starts):
                starts.append((rname, p0))
    for rname, p0 in starts:
        ax.plot(p0[0], p0[1], "s", ms=10, color="0.85", mec="k", mew=1.0, zorder=9)
        ax.annotate(rname, p0, xytext=(-6, 8), textcoords="offset points", fontsize=9, fontweight="bold",
                    ha="right", color="k")

    # paths, final positions and where avoidance switched on
    any_switch = False
    for k, (name, r) in enumerate(runs.items()):
        st = styles[k]
        for i in range(r.n_robots):
            path = r.q[:, i, :]
            ax.plot(path[:, 0], path[:, 1], color=st["color"], ls=st["ls"], lw=st["lw"], zorder=5 + 0.01 * k)
            ax.plot(path[-1, 0], path[-1, 1], "o", ms=6, color=st["color"], mec="w", mew=0.8, zorder=7)
        for ti, kind in enumerate(r.task_kinds):
            if not is_distance_task(kind):
                continue
            on, off = _switches(r, ti)
            for kk, filled in [(k_, True) for k_ in on] + [(k_, False) for k_ in off]:
                for rname in r.task_robots[ti]:
                    i = r.robot_names.index(rname)
                    ax.plot(r.q[kk, i, 0], r.q[kk, i, 1], marker="D", ms=6, ls="none", zorder=8,
                            mfc=st["color"] if filled else "w", mec=st["color"] if not filled else "w",
                            mew=1.2 if not filled else 0.8)
                    any_switch = True
        handles.insert(k, Line2D([], [], color=st["color"], ls=st["ls"], lw=st["lw"], label=name))
    handles.append(Line2D([], [], ls="none", marker="s", ms=8, color="0.85", mec="k", label="start"))
    handles.append(Line2D([], [], ls="none", marker="o", ms=6, color="0.5", mec="w", label="final position"))
    if any_switch:
        handles.append(Line2D([], [], ls="none", marker="D", ms=6, color="0.5", mec="w",
                              label="avoidance starts to switch on"))
        handles.append(Line2D([], [], ls="none", marker="D", ms=6, mfc="w", mec="0.5", mew=1.2,
                              label="avoidance fully off again"))

    boxes = np.array([map_extent(r) for r in results])
    ax.set_xlim(boxes[:, 0].min(), boxes[:, 1].max())
    ax.set_ylim(boxes[:, 2].min(), boxes[:, 3].max())
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False,
              title="runs", title_fontsize=9, alignment="left")


def fig_comparison_birdseye(runs: Dict[str, Any]) -> Figure:
    fig = _new_figure((9.5, 6.5))
    ax = fig.add_subplot(1, 1, 1)
    draw_comparison_birdseye(ax, runs)
    ax.set_title(f"{_scenario_title(runs)}paths of {len(runs)} runs")
    _place(fig, left=0.8)
    return fig


def _run_legend(ax, runs: Dict[str, Any], extra: Sequence[Any] = ()) -> None:
    """Legend of the runs, outside the axes on the right (top-right axes)."""
    styles = run_styles(len(runs))
    handles = [Line2D([], [], color=s["color"], ls=s["ls"], lw=s["lw"], label=n) for n, s in zip(runs, styles)]
    ax.legend(handles=handles + list(extra), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              frameon=False, title="runs", title_fontsize=9, alignment="left")


def fig_comparison_velocities(runs: Dict[str, Any]) -> Figure:
    styles = run_styles(len(runs))
    robots: List[str] = []
    for r in runs.values():
        robots += [n for n in r.robot_names if n not in robots]
    n = len(robots)
    if n == 1:
        fig = _new_figure((9.5, 5.5))
        grid = fig.subplots(2, 1, sharex=True, squeeze=False)
        cells = [(grid[0, 0], robots[0], 0), (grid[1, 0], robots[0], 1)]
    else:
        fig = _new_figure((13.0, max(1.9 * n + 0.9, 4.0)))
        grid = fig.subplots(n, 2, sharex=True, squeeze=False)
        cells = [(grid[i, c], rn, c) for i, rn in enumerate(robots) for c in (0, 1)]
    for ax, rname, comp in cells:
        for (_name, r), st in zip(runs.items(), styles):
            if rname in r.robot_names:
                i = r.robot_names.index(rname)
                _line(ax, r.t, r.qdot[:, i, comp], color=st["color"], ls=st["ls"], lw=st["lw"] * 0.7)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_ylabel(f"{rname} v_{'xy'[comp]} [m/s]" if n > 1 else f"v_{'xy'[comp]} [m/s]")
        ax.grid(True, alpha=0.3)
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")
    _run_legend(grid[0, -1], runs)
    who = "" if n > 1 else f" of {robots[0]}"
    fig.suptitle(f"{_scenario_title(runs)}commanded velocities{who}, one line per run", fontsize=12)
    _place(fig, top=0.7, hspace=0.2, wspace=0.25)
    return fig


def _task_union(runs: Dict[str, Any], only=None) -> List[Tuple[str, int, str]]:
    """(task name, level, kind) over all runs, by level then first appearance."""
    seen: Dict[str, Tuple[int, str, int]] = {}
    for r in runs.values():
        for i, name in enumerate(r.task_names):
            if name not in seen and (only is None or only(r, i)):
                seen[name] = (r.task_levels[i], r.task_kinds[i], len(seen))
    order = sorted(seen, key=lambda n: (seen[n][0], seen[n][2]))
    return [(n, seen[n][0], seen[n][1]) for n in order]


def _task_grid(n: int, row_height: float) -> Tuple[Figure, List[Any], Any]:
    ncols = 1 if n <= 3 else (2 if n <= 8 else 3)
    nrows = math.ceil(n / ncols)
    fig = _new_figure((9.5 if ncols == 1 else 6.0 * ncols, max(row_height * nrows + 1.0, 3.6)))
    grid = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    axes = list(grid.ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    for c in range(ncols):  # x labels on the lowest visible axes of each column
        col = [grid[r, c] for r in range(nrows) if r * ncols + c < n]
        if col:
            col[-1].set_xlabel("time [s]")
            col[-1].xaxis.set_tick_params(labelbottom=True)
    return fig, axes[:n], grid[0, -1]


def _absent_note(ax, runs: Dict[str, Any], task: str) -> None:
    absent = [n for n, r in runs.items() if task not in r.task_names]
    if absent:
        ax.text(0.01, 0.97, "task not in: " + ", ".join(absent), transform=ax.transAxes, fontsize=7,
                color="0.35", va="top")


def _note_figure(note: str, title: str) -> Figure:
    """A comparison figure with nothing to plot: ``note`` in the middle."""
    fig = _new_figure((9.5, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.text(0.5, 0.5, note, transform=ax.transAxes, ha="center", va="center", color="0.4")
    ax.set_axis_off()
    fig.suptitle(title, fontsize=12)
    _place(fig, top=0.9)
    return fig


def _name_list_text(names: Sequence[str], at_most: int = 6) -> str:
    shown = ", ".join(names[:at_most])
    return shown + (f" and {len(names) - at_most} more" if len(names) > at_most else "")


def fig_comparison_errors(runs: Dict[str, Any], log: bool = True) -> Figure:
    styles = run_styles(len(runs))
    acting = lambda r, i: bool(np.any(r.activation[:, i] > 0))  # noqa: E731
    tasks = _task_union(runs, only=acting)
    idle = [n for n, _, _ in _task_union(runs) if n not in {t for t, _, _ in tasks}]
    title = f"{_scenario_title(runs)}task errors per run (shown while the task is active)"
    if idle:
        title += f"\nnever active in any run: {_name_list_text(idle)}"
    if not tasks:
        return _note_figure("no task is ever active" if idle else "no tasks", title)
    fig, axes, corner = _task_grid(len(tasks), 2.3)
    for ax, (task, level, kind) in zip(axes, tasks):
        tops = []
        # avoidance errors e = d - d_s are signed (negative: inside the safety
        # distance): drawn as they are, on a linear axis
        signed = is_distance_task(kind)
        for (_name, r), st in zip(runs.items(), styles):
            if task not in r.task_names:
                continue
            i = r.task_names.index(task)
            if signed:
                y = np.array(r.task_error[task][:, 0], dtype=float)
                y[r.activation[:, i] <= 0] = np.nan
            else:
                y = _error_curve(r, i)
            if log and not signed:
                y = np.where(y > 0, y, np.nan)
            if np.any(np.isfinite(y)):
                tops.append(np.nanmax(y))
            _line(ax, r.t, y, color=st["color"], ls=st["ls"], lw=st["lw"] * 0.7)
            if r.is_tbg(i):
                tf = r.tbg_tf[i]
                if r.t[0] <= tf <= r.t[-1]:
                    ax.axvline(tf, color=st["color"], ls="--", lw=0.8, alpha=0.5)
                res = r.tbg_residual(i)
                if res is not None and res > 0:
                    ax.plot([tf], [res], marker="*", ms=10, color=st["color"], mec="w", mew=0.6, zorder=6)
        if signed:
            ax.axhline(0.0, color=_OBSTACLE_COLOR, ls="--", lw=1.0)
            ax.set_ylabel("e = d − d_s [m]")
            ax.text(0.99, 0.97, "below 0: inside the safety distance", transform=ax.transAxes, fontsize=7,
                    ha="right", va="top", color="0.35")
        else:
            if log:
                _log_axis(ax)
                if tops:
                    lo, hi = ax.get_ylim()
                    ax.set_ylim(max(lo, max(tops) * 1e-7), hi)
            ax.set_ylabel("‖e‖")
        ax.set_title(f"L{level} {task} ({kind}) [{_kind_unit(kind)}]", fontsize=9)
        ax.grid(True, alpha=0.3)
        _absent_note(ax, runs, task)
    extra = []
    if any(r.is_tbg(i) for r in runs.values() for i in range(r.n_tasks)):
        extra = [Line2D([], [], color="0.3", ls="--", lw=0.8, label="t_f (prescribed time)"),
                 Line2D([], [], color="0.3", ls="none", marker="*", ms=9, label="δ-residual at t_f")]
    _run_legend(corner, runs, extra)
    fig.suptitle(title, fontsize=12)
    _place(fig, top=1.0, hspace=0.45, wspace=0.3)
    return fig


def fig_comparison_activations(runs: Dict[str, Any]) -> Figure:
    styles = run_styles(len(runs))
    varying = lambda r, i: bool(np.ptp(r.activation[:, i]) > 1e-12)  # noqa: E731
    tasks = _task_union(runs, only=varying)
    shown = {t for t, _, _ in tasks}
    idle = [n for n, _, _ in _task_union(runs, only=lambda r, i: not np.any(r.activation[:, i] > 0))
            if n not in shown]
    title = f"{_scenario_title(runs)}task activations per run (tasks that switch)"
    if idle:
        title += f"\nnever active in any run: {_name_list_text(idle)}"
    if not tasks:
        return _note_figure("no task switches on or off, in any run", title)
    fig, axes, corner = _task_grid(len(tasks), 2.0)
    for ax, (task, level, kind) in zip(axes, tasks):
        for (_name, r), st in zip(runs.items(), styles):
            if task in r.task_names:
                i = r.task_names.index(task)
                _line(ax, r.t, r.activation[:, i], color=st["color"], ls=st["ls"], lw=st["lw"] * 0.7)
        ax.set_ylim(-0.05, 1.08)
        ax.set_ylabel("a_k")
        ax.set_title(f"L{level} {task} ({kind})", fontsize=9)
        ax.grid(True, alpha=0.3)
        _absent_note(ax, runs, task)
    _run_legend(corner, runs)
    fig.suptitle(title, fontsize=12)
    _place(fig, top=1.0, hspace=0.45, wspace=0.3)
    return fig


def plot_comparison(
    results: Dict[str, Any],
    out_dir: Union[str, os.PathLike],
    formats: Sequence[str] = DEFAULT_FORMATS,
    *,
    log_errors: bool = True,
    force: bool = False,
    jobs: Optional[int] = None,
) -> List[Path]:
    """Write figures comparing several runs and return the written paths.

    Parameters
    ----------
    results : dict
        ``{run name: SimulationResult or result directory}``, in legend order
        (the first run, usually ``'base'``, is drawn in black).
    out_dir : path
        Where to write ``compare_birdseye``, ``compare_velocities``,
        ``compare_errors`` and ``compare_activations``; created if missing.
    formats : sequence of str
        File formats, e.g. ``("png", "pdf")`` (default: PNG only).
    log_errors : bool
        Logarithmic y axis for the error norms.
    force : bool
        As in :func:`plot_result`.
    jobs : int, optional
        Worker processes drawing the figures (default: one per idle CPU).
    """
    if not isinstance(results, dict) or not results:
        raise InvalidArgumentError("plot_comparison: expected a non-empty dict {run name: result or directory}")
    runs = {str(name): _as_result(r)[0] for name, r in results.items()}
    formats = _check_formats(formats, "plot_comparison")
    builders = {
        "compare_birdseye": lambda: fig_comparison_birdseye(runs),
        "compare_velocities": lambda: fig_comparison_velocities(runs),
        "compare_errors": lambda: fig_comparison_errors(runs, log_errors),
        "compare_activations": lambda: fig_comparison_activations(runs),
    }
    return _write_figures(builders, COMPARISON_PANELS, out_dir, formats, force, jobs)
