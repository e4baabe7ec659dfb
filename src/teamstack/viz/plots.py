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
``compare_velocities``, ``compare_errors``, ``compare_activations``, and
``compare_convergence`` where the runs give a task a TBG gain in one run and a
constant gain in another (normalised errors, errors and speeds, t_f marked).

One colour per task, the same in every figure of a run; robots by line
style or by panel; legends beside the axes, never over the data.

Only matplotlib's object API is used (``Figure`` with an Agg canvas): no
pyplot state, works headless.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, List, Optional, Sequence, Tuple, Union

from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..errors import InvalidArgumentError

# The figure code, by concern (style, panels, write, compare); every name stays
# reachable as teamstack.viz.plots.<name>.
from .style import (DEFAULT_FORMATS, DPI, _ROBOT_PALETTE, _SHARED_PALETTE, _LINESTYLES, _OBSTACLE_COLOR,  # noqa: F401
    robot_colors, _line, _as_result, _kind_unit, _TASK_PALETTE, _ROBOT_LINESTYLES, _PATH_COLOR, task_colors,
    robot_linestyles, _task_ls, _is_signed, _has_mean_task, _moving, map_extent, _scenario_task, _robot_spec,
    switch_indices, rejoin_windows, tbg_windows, time_base, _legend_outside, _tf_handle, _residual_handle,
    _rejoin_handle, _new_figure, _title, _place)
from .panels import (_regulated_caption, draw_birdseye, _mark_tf, draw_velocity, draw_velocity_component,  # noqa: F401
    _error_curve, _task_label, draw_errors, _SUPERSCRIPT, _pow10_label, _log_axis, _limit_decades,
    _transitioning, _note, draw_activations, draw_gains, wheel_speed_series, draw_wheels)
from .write import (_save, _check_formats, _write_figures, _write_one, _COSTLY, _FORKED_BUILDERS,  # noqa: F401
    _forked_write, default_jobs, _draw_figures)
from .compare import (COMPARISON_PANELS, _RUN_PALETTE, _RUN_LINESTYLES, run_styles, _scenario_title,  # noqa: F401
    _switches, _same_track, draw_comparison_birdseye, fig_comparison_birdseye, _run_legend,
    fig_comparison_velocities, _task_union, _task_grid, _absent_note, _note_figure, _name_list_text,
    fig_comparison_errors, fig_comparison_activations, plot_comparison, GAIN_COMPARISON_PANELS,
    gain_compared_tasks, fig_comparison_convergence)

if TYPE_CHECKING:  # pragma: no cover
    from ..results.store import SimulationResult


__all__ = ["plot_result", "plot_comparison", "robot_colors", "run_styles", "PANELS", "COMPARISON_PANELS",
           "GAIN_COMPARISON_PANELS", "gain_compared_tasks"]

PANELS = ("birdseye", "velocities", "wheels", "errors", "activations", "gains", "overview")

# ----------------------------------------------------------------------------
# figures (fixed margins in inches: one layout-free draw per file)
# ----------------------------------------------------------------------------


def fig_birdseye(result: SimulationResult) -> Figure:
    caption = _regulated_caption(result)
    fig = _new_figure((7.0, 6.5 + (0.5 if caption else 0.0)))
    ax = fig.add_subplot(1, 1, 1)
    draw_birdseye(ax, result)
    ax.set_title(f"{_title(result)}bird's-eye view")
    if caption:
        fig.text(0.01, 0.01, caption, fontsize=7.5, va="bottom", ha="left", color="0.2")
    _place(fig, left=0.8, bottom=0.6 + (0.5 if caption else 0.0))
    return fig


def fig_velocities(result: SimulationResult) -> Figure:
    n = result.n_robots
    fig = _new_figure((8.0, max(1.9 * n + 1.0, 3.5)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        draw_velocity(ax, result, i, show_xlabel=(i == n - 1), legend=(i == 0))
    axes[0].set_title(f"{_title(result)}commanded velocities of the controlled points")
    _place(fig, hspace=0.15)
    return fig


def fig_wheels(result: SimulationResult) -> Figure:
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


def _error_rows(result: SimulationResult) -> List[Tuple[int, bool, List[int]]]:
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


def fig_errors(result: SimulationResult, log: bool) -> Figure:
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


def fig_activations(result: SimulationResult) -> Figure:
    fig = _new_figure((8.0, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    draw_activations(ax, result)
    ax.set_xlabel("time [s]")
    ax.set_title(f"{_title(result)}task activations (tasks not constantly active)")
    _place(fig)
    return fig


def fig_gains(result: SimulationResult) -> Figure:
    fig = _new_figure((8.0, 6.4))
    axes = fig.subplots(3, 1, sharex=True, squeeze=True)
    draw_gains(axes, result)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"{_title(result)}TBG functions: ζ(t), ζ̇(t), α(t)")
    _place(fig, hspace=0.15)
    return fig


def fig_overview(result: SimulationResult, log: bool) -> Figure:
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


def _has_unicycle(result: SimulationResult) -> bool:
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


_OVERVIEW_ROWS = (("birdseye", "velocities"), ("errors", "activations"))
_OVERVIEW_TILES = tuple(p for row in _OVERVIEW_ROWS for p in row)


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


