"""A result as one table: ``trajectory.csv`` and the series derived for it.

``teamstack run --csv`` (and ``SimulationResult.save(..., csv=True)``) write
``trajectory.csv``: one row per control sample, one header row naming each
column with its unit in brackets, e.g. ``R1_x [m]``. The columns, in order:

==========================  =======  ===========================================
column                      unit     content
==========================  =======  ===========================================
``t``                       s        time
``<R>_x``, ``<R>_y``        m        controlled point of robot R
``<R>_vx``, ``<R>_vy``      m/s      commanded velocity of that point
``<R>_axle_x``, ``_y``      m        axle centre (differential-drive robots)
``<R>_theta``               rad      heading (differential-drive robots)
``<R>_wheel_right``,        m/s      wheel speeds v_R, v_L as driven (within the
``<R>_wheel_left``                   wheel limit; differential-drive robots)
``<task>_a``                1        activation a(t) in [0, 1]
``<task>_alpha``            1/s      gain α(t) (empty while it is undefined)
``<task>_e``                m        distance tasks: signed e = d − d_s (negative
                                     inside the safety distance; d between the
                                     footprints, docs/scenarios.md)
``<task>_e1`` … ``_em``     (kind)   other tasks: the components of e(t), in the
                                     unit of the task kind (``_e`` if m = 1)
``<O>_x``, ``<O>_y``        m        centre of obstacle O
==========================  =======  ===========================================

Values are written with 10 significant digits; an undefined value (a gain
while its task is off, a heading not measured) is an empty field, which
pandas and numpy read as NaN. The arrays in ``trajectory.npz`` hold the same
data at full precision (:mod:`teamstack.results.store`).
"""

from __future__ import annotations

import csv
import io
import os
import re
from typing import Any, Dict, List, Tuple

import numpy as np

from ..scenario.registry import error_unit, is_distance_task

__all__ = ["csv_columns", "write_csv", "wheel_speed_series", "robot_spec"]


def robot_spec(result: Any, name: str) -> Dict[str, Any]:
    """The scenario entry of robot ``name`` (as the result stores it; {} if absent)."""
    sc = result.scenario if isinstance(result.scenario, dict) else {}
    for r in sc.get("robots", []) or []:
        if isinstance(r, dict) and r.get("name") == name:
            return r
    return {}


_GEOMETRY = ("lookahead", "axle_length", "wheel_diameter")


def wheel_speed_series(result: Any) -> Dict[str, Dict[str, Any]]:
    """Per differential-drive robot: ``right``/``left`` wheel speeds [m/s]
    as driven (saturated) and as demanded (``right_demand``/``left_demand``),
    and ``limit`` (None without one), from the commanded velocity of the
    controlled point and the heading (the core's input-output linearization)."""
    from .._core import RobotParams, wheel_speeds

    out: Dict[str, Dict[str, Any]] = {}
    for j, name in enumerate(result.robot_names):
        spec = robot_spec(result, name)
        if spec.get("model") != "unicycle":
            continue
        # the robot's geometry as the scenario resolved it (the core's defaults otherwise)
        kw = {k: float(spec[k]) for k in _GEOMETRY if spec.get(k) is not None}
        limit = spec.get("max_wheel_speed")
        sat = RobotParams("unicycle", max_wheel_speed=limit, **kw)
        free = RobotParams("unicycle", **kw)
        theta = result.pose[:, j, 2]
        u = result.qdot[:, j, :]
        ws = np.full((len(theta), 2), np.nan)  # undefined where the pose or the command is (a lab run's gap)
        wd = ws.copy()
        for k in np.nonzero(np.isfinite(theta) & np.all(np.isfinite(u), axis=1))[0]:
            ws[k] = wheel_speeds(sat, float(theta[k]), u[k])
            wd[k] = wheel_speeds(free, float(theta[k]), u[k])
        out[name] = {"right": ws[:, 0], "left": ws[:, 1], "right_demand": wd[:, 0], "left_demand": wd[:, 1],
                     "limit": None if limit is None else float(limit)}
    return out


def _task_columns(result: Any, i: int) -> List[Tuple[str, str, np.ndarray]]:
    name, kind = result.task_names[i], result.task_kinds[i]
    cols = [(f"{name}_a", "1", result.activation[:, i]), (f"{name}_alpha", "1/s", result.gain[:, i])]
    e = np.asarray(result.task_error[name], dtype=float)
    if is_distance_task(kind):
        cols.append((f"{name}_e", "m", e[:, 0]))  # e = d - d_s: signed
    elif e.shape[1] == 1:
        cols.append((f"{name}_e", error_unit(kind), e[:, 0]))
    else:
        unit = error_unit(kind)
        cols += [(f"{name}_e{k + 1}", unit, e[:, k]) for k in range(e.shape[1])]
    return cols


def csv_columns(result: Any) -> List[Tuple[str, str, np.ndarray]]:
    """``(name, unit, values)`` of every column of ``trajectory.csv``, in order
    (the table in this module's docstring)."""
    cols: List[Tuple[str, str, np.ndarray]] = [("t", "s", result.t)]
    wheels = wheel_speed_series(result)
    for j, r in enumerate(result.robot_names):
        cols += [(f"{r}_x", "m", result.q[:, j, 0]), (f"{r}_y", "m", result.q[:, j, 1]),
                 (f"{r}_vx", "m/s", result.qdot[:, j, 0]), (f"{r}_vy", "m/s", result.qdot[:, j, 1])]
        if r in wheels:
            cols += [(f"{r}_axle_x", "m", result.pose[:, j, 0]), (f"{r}_axle_y", "m", result.pose[:, j, 1]),
                     (f"{r}_theta", "rad", result.pose[:, j, 2]),
                     (f"{r}_wheel_right", "m/s", wheels[r]["right"]),
                     (f"{r}_wheel_left", "m/s", wheels[r]["left"])]
    for i in range(result.n_tasks):
        cols += _task_columns(result, i)
    for o, name in enumerate(result.obstacle_names):
        cols += [(f"{name}_x", "m", result.obstacle_position[:, o, 0]),
                 (f"{name}_y", "m", result.obstacle_position[:, o, 1])]
    return cols


def write_csv(result: Any, path: "os.PathLike[str] | str") -> None:
    """Write ``trajectory.csv`` of ``result`` to ``path`` (not atomic: the
    caller writes into a directory committed when complete)."""
    cols = csv_columns(result)
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow([f"{name} [{unit}]" for name, unit, _ in cols])
    table = np.column_stack([np.asarray(v, dtype=float) for _, _, v in cols])
    body = io.StringIO()
    np.savetxt(body, table, delimiter=",", fmt="%.10g")
    text = re.sub(r"-?nan", "", body.getvalue())  # an undefined value: an empty field
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(header.getvalue())
        fh.write(text)
