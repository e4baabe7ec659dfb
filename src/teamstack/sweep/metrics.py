"""One row of summary metrics per run, read from :attr:`SimulationResult.summary`.

Nothing is recomputed here: the δ-residual, the error at t_f and its ratio,
the largest velocity jump, clearances and step times are the summary's own
numbers (``teamstack.results.store``), renamed to flat column names:

==================================  ===========================================
column                              summary entry
==================================  ===========================================
``task.<name>.error_at_tf``         ``tasks[name].error_at_tf`` (TBG tasks)
``task.<name>.residual``            ``tasks[name].residual``
``task.<name>.ratio_to_residual``   ``tasks[name].error_at_tf_over_residual``
``task.<name>.error_end``           ``tasks[name].error_end`` (every task)
``max_velocity_jump``               ``max_velocity_jump.value`` [m/s]
``obstacle.<name>.min_clearance``   ``obstacles[name].min_clearance`` [m]
``obstacle.<name>.min_body_clearance``, ``.body_contact_events``
                                    the same entries of ``obstacles[name]``
``pair.<Ri>.<Rj>.min_distance``     ``robot_pairs[..].min_distance`` [m]
``pair.<Ri>.<Rj>.min_body_clearance`` ``robot_pairs[..].min_body_clearance`` [m]
``pair.<Ri>.<Rj>.min_clearance``    ``robot_pairs[..].min_clearance`` [m] (pairs a
                                    pair-avoidance task keeps apart: the distance
                                    it keeps minus its safety distance)
``pair.<Ri>.<Rj>.safety_distance``  ``robot_pairs[..].safety_distance`` [m]
``pair.<Ri>.<Rj>.safety_contact_events``  ``robot_pairs[..].safety_contact_events``
``pair.<Ri>.<Rj>.safety_contact``   ``robot_pairs[..].safety_contact_samples > 0``
``step_time_us.median`` / ``.max``  ``step_wall_time_us``
==================================  ===========================================

Other summary entries (``body_contacts.events``, ``saturation.ticks`` — wheel
limit hits —, ...) are added as ``<key>`` or ``<key>.<sub>`` columns when they
are numbers or booleans, so new result records show up in sweeps without
changes here.

Success flags: ``success.arrived`` (every TBG task whose t_f lies in the run
ends within ``residual_ratio_max`` δ-residuals), ``success.clear`` (every
obstacle clearance and every kept robot pair's clearance >= ``min_clearance``),
``success`` (both).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional

__all__ = ["metrics_row", "TIMING_COLUMNS"]

_KNOWN = {"n_robots", "n_tasks", "n_levels", "simulated_time", "n_control_steps", "solve_count_max", "tasks",
          "max_velocity_jump", "obstacles", "robot_pairs", "step_wall_time_us"}

TIMING_COLUMNS = ("step_time_us.median", "step_time_us.max", "wall_time_s", "cpu_time_s")
"""Columns that measure time (wall or CPU): the only ones that differ between repeated runs."""


def _num(x: Any) -> Optional[float]:
    """A finite number (counts stay integers), else None."""
    if x is None or isinstance(x, bool):
        return None
    if isinstance(x, int):
        return x
    f = float(x)
    return f if math.isfinite(f) else None


def _extra(key: str, value: Any, out: Dict[str, Any]) -> None:
    if isinstance(value, bool):
        out[key] = value
    elif isinstance(value, (int, float)):
        out[key] = _num(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            if isinstance(v, (bool, int, float, dict)):
                _extra(f"{key}.{k}", v, out)


def metrics_row(summary: Dict[str, Any], *, residual_ratio_max: float, min_clearance: float) -> Dict[str, Any]:
    """The metric columns of one run from its summary."""
    row: Dict[str, Any] = {}
    arrived = True
    for name, task in (summary.get("tasks") or {}).items():
        if task.get("tf") is not None:
            ratio = _num(task.get("error_at_tf_over_residual"))
            row[f"task.{name}.error_at_tf"] = _num(task.get("error_at_tf"))
            row[f"task.{name}.residual"] = _num(task.get("residual"))
            row[f"task.{name}.ratio_to_residual"] = ratio
            if task.get("t_at_tf") is not None:  # tf inside the run: the claim applies
                arrived = arrived and ratio is not None and ratio <= residual_ratio_max
        row[f"task.{name}.error_end"] = _num(task.get("error_end"))
    row["max_velocity_jump"] = _num((summary.get("max_velocity_jump") or {}).get("value"))
    clear = True
    for name, ob in (summary.get("obstacles") or {}).items():
        c = _num(ob.get("min_clearance"))
        row[f"obstacle.{name}.min_clearance"] = c
        clear = clear and c is not None and c >= min_clearance
        if "min_body_clearance" in ob:  # robot bodies (footprints) against the obstacle's disc
            row[f"obstacle.{name}.min_body_clearance"] = _num(ob.get("min_body_clearance"))
            row[f"obstacle.{name}.body_contact_events"] = _num(ob.get("body_contact_events"))
    for pair in summary.get("robot_pairs") or []:
        a, b = pair["robots"]
        row[f"pair.{a}.{b}.min_distance"] = _num(pair.get("min_distance"))
        if "min_body_clearance" in pair:
            row[f"pair.{a}.{b}.min_body_clearance"] = _num(pair.get("min_body_clearance"))
        if "safety_distance" in pair:  # a pair-avoidance task keeps these two apart
            c = _num(pair.get("min_clearance"))
            row[f"pair.{a}.{b}.safety_distance"] = _num(pair.get("safety_distance"))
            row[f"pair.{a}.{b}.min_clearance"] = c
            row[f"pair.{a}.{b}.safety_contact_events"] = _num(pair.get("safety_contact_events"))
            row[f"pair.{a}.{b}.safety_contact"] = bool(pair.get("safety_contact_samples"))
            clear = clear and c is not None and c >= min_clearance
    timing = summary.get("step_wall_time_us") or {}
    row["step_time_us.median"] = _num(timing.get("median"))
    row["step_time_us.max"] = _num(timing.get("max"))
    for key, value in summary.items():
        if key not in _KNOWN:
            _extra(key, value, row)
    row["success.arrived"] = bool(arrived)
    row["success.clear"] = bool(clear)
    row["success"] = bool(arrived and clear)
    return row
