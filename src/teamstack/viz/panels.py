"""The panels of a run's figures, each drawn into given axes: bird's-eye map,
velocities, task errors, activations, gains and wheel speeds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Dict, List, Sequence

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from ..results.table import wheel_speed_series  # noqa: F401  (the figures' wheel speeds: one definition)
from ..scenario.registry import is_distance_task
from .style import (_OBSTACLE_COLOR, _PATH_COLOR, _has_mean_task, _is_signed, _kind_unit, _legend_outside,
    _line, _moving, _rejoin_handle, _residual_handle, _scenario_task, _task_ls, _tf_handle,
    map_extent, rejoin_windows, robot_linestyles, switch_indices, task_colors, time_base)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from ..results.store import SimulationResult


def _regulated_caption(result: SimulationResult) -> str:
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


def draw_birdseye(ax: Axes, result: SimulationResult, *, legend: bool = True, label_robots: bool = True) -> None:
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


def _mark_tf(ax: Axes, result: SimulationResult, label: bool = False) -> None:
    """Light vertical lines at each TBG tf (context for time plots)."""
    for tf in sorted({tf for tf in result.tbg_tf if tf is not None}):
        if result.t[0] <= tf <= result.t[-1]:
            ax.axvline(tf, color="0.75", lw=0.8, ls="--", zorder=0)


_VX_COLOR, _VY_COLOR = "k", "#1f5fbf"


def draw_velocity(ax: Axes, result: SimulationResult, i: int, *, show_xlabel: bool = True, legend: bool = True) -> None:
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


def draw_velocity_component(ax: Axes, result: SimulationResult, comp: int) -> None:
    styles = robot_linestyles(result)
    for i, name in enumerate(result.robot_names):
        _line(ax, result.t, result.qdot[:, i, comp], color=(_VX_COLOR, _VY_COLOR)[comp], ls=styles[name],
              lw=1.2, label=name)
    ax.axhline(0, color="0.6", lw=0.6)
    _mark_tf(ax, result)
    ax.set_ylabel(f"v_{'xy'[comp]} [m/s]")
    ax.grid(True, alpha=0.3)


def _error_curve(result: SimulationResult, i: int) -> np.ndarray:
    """‖e‖ of task i (signed e = d − d_s for distance tasks), NaN while the task is off."""
    if _is_signed(result, i):
        y = np.array(result.task_error[result.task_names[i]][:, 0], dtype=float)
    else:
        y = result.error_norm(result.task_names[i]).copy()
    y[result.activation[:, i] <= 0] = np.nan
    return y


def _task_label(result: SimulationResult, i: int, with_level: bool = False) -> str:
    name = result.task_names[i]
    label = f"L{result.task_levels[i]} {name}" if with_level else name
    label += f" [{_kind_unit(result.task_kinds[i])}]"
    if result.is_tbg(i):
        s = result.summary["tasks"][name]
        ratio = s.get("error_at_tf_over_residual")
        if ratio is not None:
            label += f", ‖e(t_f)‖ = {ratio:.2g}× residual"
    return label


def draw_errors(ax: Axes, result: SimulationResult, indices: Sequence[int], *, log: bool, label_level: bool = False,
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
            assert tf is not None  # a TBG task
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


def _log_axis(ax: Axes) -> None:
    """A logarithmic y axis with plain-text decade labels and no minor ticks
    (math-text tick labels and minor ticks cost more to draw than the data)."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(_pow10_label))
    ax.yaxis.set_minor_locator(NullLocator())


def _limit_decades(ax: Axes, result: SimulationResult, indices: Sequence[int], decades: float = 7.0) -> None:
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


def _transitioning(result: SimulationResult) -> List[int]:
    a = result.activation
    return [i for i in range(result.n_tasks) if np.any(np.abs(a[:, i] - 1.0) > 1e-12)]


def _note(ax: Axes, note: str) -> None:
    ax.text(0.5, 0.5, note, transform=ax.transAxes, ha="center", va="center", color="0.4")


def draw_activations(ax: Axes, result: SimulationResult, *, legend: bool = True) -> List[Any]:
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


def draw_gains(axes: Sequence[Axes], result: SimulationResult) -> None:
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
            if tf is not None and result.t[0] <= tf <= result.t[-1]:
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


def draw_wheels(ax: Axes, result: SimulationResult, name: str, series: Dict[str, Any], *,
                legend: bool = True) -> None:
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
