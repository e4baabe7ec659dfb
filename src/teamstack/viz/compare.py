"""Comparison figures of several runs (a scenario and its variants): one colour
and line style per run.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from ..errors import InvalidArgumentError
from ..scenario.registry import is_distance_task
from .style import (DEFAULT_FORMATS, _OBSTACLE_COLOR, _as_result, _kind_unit, _line, _moving, _new_figure,
    _place, map_extent, robot_colors)
from .panels import _error_curve, _log_axis
from .write import _check_formats, _write_figures

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from ..results.store import SimulationResult


COMPARISON_PANELS = ("compare_birdseye", "compare_velocities", "compare_errors", "compare_activations")
#: written in addition when the runs compare a TBG with a constant gain (:func:`gain_compared_tasks`)
GAIN_COMPARISON_PANELS = ("compare_convergence",)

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


def _switches(result: SimulationResult, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """Sample indices where task i leaves 0 (switch-on starts) and gets back to 0."""
    a = result.activation[:, i] > 1e-9
    return np.nonzero(a[1:] & ~a[:-1])[0] + 1, np.nonzero(~a[1:] & a[:-1])[0] + 1


def _same_track(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, atol=1e-9, equal_nan=True))


def draw_comparison_birdseye(ax: Axes, runs: Dict[str, Any]) -> None:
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
        ax.annotate(rname, (float(p0[0]), float(p0[1])), xytext=(-6, 8), textcoords="offset points", fontsize=9,
                    fontweight="bold", ha="right", color="k")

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


def _run_legend(ax: Axes, runs: Dict[str, Any], extra: Sequence[Any] = ()) -> None:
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


def _task_union(runs: Dict[str, Any], only: Optional[Callable[[SimulationResult, int], Any]] = None
                ) -> List[Tuple[str, int, str]]:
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


def _absent_note(ax: Axes, runs: Dict[str, Any], task: str) -> None:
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


def gain_compared_tasks(runs: Dict[str, Any]) -> List[str]:
    """Tasks that have a TBG gain in some runs and a constant gain in others
    (a comparison of gains, e.g. the bundled ``tbg_vs_exponential``)."""
    kinds: Dict[str, set] = {}
    for r in runs.values():
        for i, name in enumerate(r.task_names):
            kinds.setdefault(name, set()).add(r.is_tbg(i))
    return [n for n, _, _ in _task_union(runs) if kinds.get(n) == {True, False}]


def _switch_on_index(result: SimulationResult, i: int) -> Optional[int]:
    """First sample where task i is active (its e(t0) for normalising), or None."""
    on = np.nonzero(result.activation[:, i] > 0)[0]
    return int(on[0]) if on.size else None


def fig_comparison_convergence(runs: Dict[str, Any]) -> Figure:
    """Normalised errors ‖e(t)‖/‖e(t0)‖, errors ‖e(t)‖ and speeds of the tasks
    whose gain differs between the runs: one colour per run, one line style per
    task (its initial error); t_f of the TBG runs dashed, the δ-residual level
    dotted."""
    styles = run_styles(len(runs))
    tasks = gain_compared_tasks(runs)
    title = f"{_scenario_title(runs)}exponential (constant gain) versus TBG: the same tasks from several initial errors"
    if not tasks:
        return _note_figure("no task has a TBG gain in one run and a constant gain in another", title)
    fig = _new_figure((10.0, 9.0))
    axes = fig.subplots(3, 1, sharex=True, squeeze=True)
    # tasks by line style (none of them the dashes of t_f), runs by colour
    task_styles = ["-", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 1)), (0, (3, 1, 1, 1))]
    task_ls = {name: task_styles[k % len(task_styles)] for k, name in enumerate(tasks)}
    e0_of: Dict[str, float] = {}
    tfs, levels = set(), set()
    for (_run, r), st in zip(runs.items(), styles):
        for name in tasks:
            if name not in r.task_names:
                continue
            i = r.task_names.index(name)
            k0 = _switch_on_index(r, i)
            if k0 is None:
                continue
            err = np.linalg.norm(r.task_error[name], axis=1).astype(float)
            err[: k0] = np.nan
            e0 = float(err[k0])
            e0_of.setdefault(name, e0)
            robots = [r.robot_names.index(n) for n in r.task_robots[i]]
            speed = np.linalg.norm(r.qdot[:, robots, :].reshape(len(r.t), -1), axis=1)
            kw = dict(color=st["color"], ls=task_ls[name], lw=max(st["lw"] * 0.6, 1.0))
            if e0 > 0:
                _line(axes[0], r.t, np.where(err > 0, err / e0, np.nan), **kw)
            _line(axes[1], r.t, np.where(err > 0, err, np.nan), **kw)
            _line(axes[2], r.t, speed, **kw)
            if r.is_tbg(i):
                tfs.add(float(r.tbg_tf[i]))
                d, a0 = r.delta[i], r.tbg_alpha0[i]
                levels.add(float(np.exp(-a0 * (r.tbg_tf[i] - r.tbg_t0[i])) * d / (1 + d)))
    for ax in axes:
        for tf in sorted(tfs):
            ax.axvline(tf, color="0.3", ls="--", lw=0.9)
        ax.grid(True, alpha=0.3)
    for level in sorted(levels):
        axes[0].axhline(level, color="0.3", ls=":", lw=1.1)
    for ax in axes[:2]:
        _log_axis(ax)
    lo, hi = axes[0].get_ylim()
    axes[0].set_ylim(max(lo, 1e-4), max(hi, 1.5))
    axes[0].set_ylabel("‖e(t)‖ / ‖e(t0)‖")
    axes[0].set_title("normalised errors: the curves of one run coincide (ė = −α e scales with e(t0))", fontsize=9)
    axes[1].set_ylabel("‖e(t)‖")
    axes[1].set_title("errors", fontsize=9)
    axes[2].set_ylabel("speed ‖q̇‖ [m/s]")
    axes[2].set_title("speeds: a constant gain jumps at the switch-on, TBG starts from zero", fontsize=9)
    axes[2].set_xlabel("time [s]")
    extra: List[Any] = [Line2D([], [], color="0.3", ls=task_ls[n], lw=1.2,
                               label=f"{n}: ‖e(t0)‖ = {e0_of[n]:.3g}") for n in tasks if n in e0_of]
    if tfs:
        extra.append(Line2D([], [], color="0.3", ls="--", lw=0.9, label="t_f (prescribed time, TBG)"))
    if levels:
        extra.append(Line2D([], [], color="0.3", ls=":", lw=1.1, label="δ-residual level δ/(1+δ)"))
    handles = [Line2D([], [], color=st["color"], ls="-", lw=2.0, label=n) for n, st in zip(runs, styles)]
    axes[0].legend(handles=handles + extra, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                   frameon=False, title="runs (colour), tasks (line style)", title_fontsize=9, alignment="left")
    fig.suptitle(title, fontsize=11)
    _place(fig, top=0.8, hspace=0.3)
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
        ``compare_errors`` and ``compare_activations`` (and
        ``compare_convergence`` when the runs compare a TBG with a constant
        gain); created if missing.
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
        "compare_convergence": lambda: fig_comparison_convergence(runs),
    }
    panels = list(COMPARISON_PANELS) + (list(GAIN_COMPARISON_PANELS) if gain_compared_tasks(runs) else [])
    return _write_figures(builders, panels, out_dir, formats, force, jobs)
