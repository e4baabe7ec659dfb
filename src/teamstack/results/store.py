"""The result of one simulation: arrays, a summary of the measurable claims, files.

A :class:`SimulationResult` holds everything a run produced, sampled at the
control rate (K samples, N robots, T tasks, O obstacles):

=====================  ==========  ==============================================
field                  shape       meaning
=====================  ==========  ==============================================
``t``                  (K,)        time [s], strictly increasing
``q``                  (K, N, 2)   controlled points [m]
``qdot``               (K, N, 2)   commanded velocities of the points [m/s]
``pose``               (K, N, 3)   axle centre x, y [m] and heading [rad]
                                   (heading NaN for single integrators)
``activation``         (K, T)      activation a_k(t) in [0, 1]
``gain``               (K, T)      gain alpha(t) [1/s] (NaN allowed when inactive)
``task_error[name]``   (K, m)      task error e(t) of the named task
``obstacle_position``  (K, O, 2)   obstacle centres [m]
``obstacle_safety``    (O,)        safety distances d_s [m]
``step_wall_time``     (K,)        wall time of each control step [s]
``solve_count``        (K,)        hierarchy solves of each control step
=====================  ==========  ==============================================

plus the safety distances of the robot pairs that pair-avoidance tasks keep
apart (``pair_safety``: ``{robots: [a, b], safety_distance, between}``
entries), the scenario description and the geometry used for drawing. Every
clearance of the summary (obstacles, body contacts, robot pairs) is reduced
by one function, :func:`clearance_record`.

:attr:`SimulationResult.tasks` holds one :class:`TaskRecord` per task, in
the scenario's order (then the tasks its events insert): its name, level,
kind and robots, its error (K, m), activation (K,) and gain alpha(t) (K,),
its configured TBG window (:class:`GainWindow`, None for a constant gain) and
the TBG windows its gain actually used in the run (``gain_windows``: the
configured one, then each rejoin window, as the controller reported them).
``result.task("goal_R1")`` looks one up by name. The per-task columns above
(``activation``, ``gain``, ``task_error``) and lists (``task_names``,
``task_levels``, ``task_kinds``, ``task_robots``, ``tbg_t0``, ``tbg_tf``,
``delta``, ``tbg_alpha0``) are read-only views of the records.

On disk a result is a directory with ``trajectory.npz`` (the arrays),
``summary.json`` (:attr:`SimulationResult.summary` plus a ``meta`` block) and,
optionally, ``trajectory.csv`` (positions, velocities, wheel speeds, task
errors, activations and gains; columns in :mod:`teamstack.results.table`). :meth:`SimulationResult.save` writes the
directory atomically (through :mod:`teamstack.results.output`, which never
touches a file teamstack did not write) and :func:`load_result` reads it
back exactly.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from dataclasses import dataclass, field
from typing import Any, Callable, ContextManager, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .. import _core
from ..errors import InvalidArgumentError, ResultNotFoundError, RobotIndexError, ShapeError, TeamstackError
from .output import output_directory

__all__ = [
    "SimulationResult",
    "TaskRecord",
    "GainWindow",
    "load_result",
    "atomic_directory",
    "clearance_record",
    "ResultNotFoundError",
    "RESULT_FORMAT",
    "RESULT_FORMAT_VERSION",
]

RESULT_FORMAT = "teamstack-result"
RESULT_FORMAT_VERSION = 1

TRAJECTORY_FILE = "trajectory.npz"
SUMMARY_FILE = "summary.json"
CSV_FILE = "trajectory.csv"
_ERROR_PREFIX = "error__"

_GEOMETRY_KEYS = ("circles", "targets", "mean_target", "formation")
_EXTRA_PREFIX = "extra__"
_SUMMARY_KEYS = ("n_robots", "n_tasks", "n_levels", "simulated_time", "n_control_steps", "solve_count_max", "tasks",
                 "max_velocity_jump", "obstacles", "robot_pairs", "body_contacts", "saturation", "step_wall_time_us",
                 "meta")


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------


def _float_array(name: str, value: Any, shape: Sequence[Optional[int]], spec: str) -> np.ndarray:
    """Copy ``value`` to a read-only float64 array of the given shape.

    ``shape`` may contain None for a free dimension; ``spec`` is the symbolic
    shape used in the error message, e.g. ``"(K, N, 2)"``.
    """
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name}: expected a numeric array of shape {spec}; {exc}") from None
    _check_shape(name, arr, shape, spec)
    arr.setflags(write=False)
    return arr


def _check_shape(name: str, arr: np.ndarray, shape: Sequence[Optional[int]], spec: str) -> None:
    ok = arr.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, arr.shape))
    if not ok:
        expected = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ShapeError(f"{name}: expected shape {spec} = {expected}, got {tuple(arr.shape)}")


def _name_list(field: str, value: Any) -> List[str]:
    if value is None:
        return []
    if isinstance(value, str):
        raise InvalidArgumentError(f"{field}: expected a list of strings, got the string {value!r}")
    out = [str(v) for v in value]
    seen = set()
    for v in out:
        if not v:
            raise InvalidArgumentError(f"{field}: names must be non-empty strings")
        if v in seen:
            raise InvalidArgumentError(f"{field}: duplicate name {v!r}; names must be unique")
        seen.add(v)
    return out


def _optional_floats(field: str, value: Any, n: int) -> List[Optional[float]]:
    if value is None:
        return [None] * n
    out: List[Optional[float]] = []
    for v in value:
        if v is None:
            out.append(None)
            continue
        f = float(v)
        if math.isnan(f):
            out.append(None)
        elif math.isinf(f):
            raise InvalidArgumentError(f"{field}: expected finite numbers or None, got {f}")
        else:
            out.append(f)
    if len(out) != n:
        raise ShapeError(f"{field}: expected one entry per task (T = {n}), got {len(out)}")
    return out


def _jsonable(value: Any, where: str) -> Any:
    """Plain-Python, JSON-able copy of ``value`` (numpy scalars/arrays become
    numbers/lists, tuples become lists, non-finite floats become None)."""
    return _json_copy(value, (where,))


def _json_copy(value: Any, where: Tuple[Any, ...]) -> Any:
    # ``where`` holds the path's parts (a str key, an int index), joined only for an error message
    t = type(value)
    if t is float:  # the plain types first: a result's scenario is mostly these
        return value if math.isfinite(value) else None
    if value is None or t is str or t is bool or t is int:
        return value
    if t is dict or isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise InvalidArgumentError(f"{_where(where)}: mapping keys must be strings, got {k!r}")
            out[k] = _json_copy(v, where + (k,))
        return out
    if t is list or t is tuple or isinstance(value, (list, tuple)):
        return [_json_copy(v, where + (i,)) for i, v in enumerate(value)]
    if isinstance(value, str):
        return value
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.ndarray):
        return _json_copy(value.tolist(), where)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise InvalidArgumentError(f"{_where(where)}: value of type {type(value).__name__} is not JSON-able")


def _where(parts: Tuple[Any, ...]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else p if i == 0 else f".{p}" for i, p in enumerate(parts))


def _point(value: Any, where: str) -> List[float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,):
        raise ShapeError(f"{where}: expected a point [x, y], got shape {arr.shape}")
    return [float(arr[0]), float(arr[1])]


def _normalize_geometry(geometry: Optional[Mapping[str, Any]], robot_names: Sequence[str]) -> Dict[str, Any]:
    geometry = {} if geometry is None else dict(geometry)
    out: Dict[str, Any] = {"circles": [], "targets": [], "mean_target": None, "formation": []}
    for i, c in enumerate(geometry.get("circles") or []):
        out["circles"].append(
            {"center": _point(c["center"], f"geometry.circles[{i}].center"), "radius": float(c["radius"]),
             "tasks": [str(n) for n in c.get("tasks") or ()]}  # the tasks on the circle (plot colours)
        )
    for i, tg in enumerate(geometry.get("targets") or []):
        robot = str(tg["robot"])
        if robot not in robot_names:
            raise RobotIndexError(
                f"geometry.targets[{i}].robot: unknown robot {robot!r}; robots are {list(robot_names)}"
            )
        out["targets"].append({"robot": robot, "position": _point(tg["position"], f"geometry.targets[{i}].position"),
                               "task": str(tg.get("task") or "")})  # the task reaching it ("" if unknown)
    if geometry.get("mean_target") is not None:
        out["mean_target"] = _point(geometry["mean_target"], "geometry.mean_target")
    for i, f in enumerate(geometry.get("formation") or []):
        n = int(f["n"])
        if n < 2:
            raise InvalidArgumentError(f"geometry.formation[{i}].n: expected at least 2 vertices, got {n}")
        out["formation"].append(
            {"center": _point(f["center"], f"geometry.formation[{i}].center"), "radius": float(f["radius"]), "n": n}
        )
    # Keys this module does not draw are kept (JSON-normalized) for other tools.
    for key, value in geometry.items():
        if key not in _GEOMETRY_KEYS:
            out[key] = _jsonable(value, f"geometry.{key}")
    return out


def _finite_or_none(x: Any) -> Optional[float]:
    if x is None:
        return None
    f = float(x)
    return f if math.isfinite(f) else None


def _nearest_index(t: np.ndarray, time: float) -> int:
    return int(np.argmin(np.abs(t - time)))


def clearance_record(c: np.ndarray) -> Optional[Dict[str, Any]]:
    """The one definition of a clearance's summary: ``c`` (K,) or (K, M) clearances [m]
    over time (negative: inside; NaN: unknown).

    Returns None when no sample is finite, else ``min`` (smallest clearance), ``k``
    and ``column`` (where it occurs), ``events`` (how many times a column goes from
    >= 0 to < 0 between two samples), ``initial`` (columns < 0 at the first sample)
    and ``samples`` (samples < 0, over all columns). Obstacles, body contacts and the
    robot pairs' safety distances are all reported through it.
    """
    c2 = c.reshape(c.shape[0], -1)
    if not np.any(np.isfinite(c2)):
        return None
    k, col = np.unravel_index(int(np.nanargmin(c2)), c2.shape)
    inside = c2 < 0.0
    return {"min": float(c2[k, col]), "k": int(k), "column": int(col),
            "events": int(np.sum(inside[1:] & ~inside[:-1])), "initial": int(np.sum(inside[0])),
            "samples": int(np.sum(inside))}


def _pair_safety(value: Any, robot_names: Sequence[str]) -> Dict[Tuple[str, str], Dict[str, Any]]:
    """Normalize ``pair_safety`` entries {robots: [a, b], safety_distance, between} (one per pair,
    the largest safety distance when several tasks keep the same pair apart)."""
    out: Dict[Tuple[str, str], Dict[str, Any]] = {}
    for i, entry in enumerate(value or []):
        where = f"pair_safety[{i}]"
        try:
            a, b = (str(r) for r in entry["robots"])
            ds = float(entry["safety_distance"])
            between = str(entry.get("between", "bodies"))
        except (KeyError, TypeError, ValueError):
            raise InvalidArgumentError(f"{where}: expected {{robots: [a, b], safety_distance: d, between: "
                                       f"'bodies' | 'centres'}}, got {entry!r}") from None
        for r in (a, b):
            if r not in robot_names:
                raise RobotIndexError(f"{where}.robots: unknown robot {r!r}; robots are {list(robot_names)}")
        if a == b:
            raise InvalidArgumentError(f"{where}.robots: expected two different robots, got {a!r} twice")
        if not (math.isfinite(ds) and ds >= 0):
            raise InvalidArgumentError(f"{where}.safety_distance: expected a finite distance >= 0 [m], got {ds}")
        if between not in ("bodies", "centres"):
            raise InvalidArgumentError(f"{where}.between: expected 'bodies' or 'centres', got {between!r}")
        key = (a, b) if robot_names.index(a) < robot_names.index(b) else (b, a)
        if key not in out or ds > out[key]["safety_distance"]:
            out[key] = {"robots": list(key), "safety_distance": ds, "between": between}
    return out


# ----------------------------------------------------------------------------
# the result
# ----------------------------------------------------------------------------


class GainWindow(NamedTuple):
    """A prescribed-time (TBG) window of a task's gain: converging from ``t0`` to ``tf`` [s] with
    ``alpha0`` [1/s] and ``delta`` (docs/design.md#gains)."""

    t0: float
    tf: float
    alpha0: float
    delta: float


@dataclass(frozen=True, eq=False)
class TaskRecord:
    """One task of a run: its metadata and its sampled arrays (read-only, K samples).

    ``tbg`` is the configured TBG window (None for a constant gain); ``gain_windows`` the TBG
    windows the controller's gain used during the run, in order: the configured one, then one
    per rejoin after giving way (``rejoin_time``). Results saved before the windows were
    recorded load with ``gain_windows`` = the configured window only.
    """

    name: str
    level: int
    kind: str
    robots: Tuple[str, ...]
    error: np.ndarray = field(repr=False)
    """(K, m) task error e(t)."""
    activation: np.ndarray = field(repr=False)
    """(K,) activation in [0, 1]."""
    gain: np.ndarray = field(repr=False)
    """(K,) gain alpha(t) [1/s] (NaN while the task is absent)."""
    tbg: Optional[GainWindow]
    """The configured TBG window (None for a constant gain)."""
    gain_windows: Tuple[GainWindow, ...]
    """The TBG windows the gain used, in order (the configured one, then each rejoin's)."""

    @property
    def dim(self) -> int:
        """Task dimension m."""
        return int(self.error.shape[1])

    def error_norm(self) -> np.ndarray:
        """‖e(t)‖, shape (K,)."""
        return np.linalg.norm(self.error, axis=1)


def _windows(field: str, value: Any, names: Sequence[str]) -> List[Tuple[GainWindow, ...]]:
    if len(value) != len(names):
        raise ShapeError(f"{field}: expected one entry per task (T = {len(names)}), got {len(value)}")
    out = []
    for name, ws in zip(names, value):
        items = []
        for w in ws:
            if len(w) != 4:
                raise ShapeError(f"{field}: task {name!r}: expected windows (t0, tf, alpha0, delta), got {w!r}")
            win = GainWindow(*(float(x) for x in w))
            if not (math.isfinite(win.t0) and math.isfinite(win.tf) and win.tf > win.t0 and win.delta > 0
                    and win.alpha0 >= 0):
                raise InvalidArgumentError(f"{field}: task {name!r}: expected t0 < tf, delta > 0 and alpha0 >= 0, "
                                           f"got {tuple(win)}")
            items.append(win)
        out.append(tuple(items))
    return out


class SimulationResult:
    """Arrays and metadata of one simulation run (see the module docstring).

    Only ``t``, ``q``, ``qdot`` and ``robot_names`` are required; everything
    else defaults to "nothing of that kind" (no tasks, no obstacles, unknown
    step times as NaN, heading NaN).

    The arrays are copied to read-only float64 (``solve_count``: int64) arrays.
    Shape problems raise :class:`teamstack.errors.ShapeError` naming the field
    and the expected shape.

    The tasks are given either as ``tasks`` (:class:`TaskRecord` s) or, field by
    field, as ``task_names``, ``task_levels``, ... (one entry per task) with
    TBG metadata, None where not applicable: ``tbg_t0``/``tbg_tf`` (the
    prescribed-time window [s]), ``delta`` and ``tbg_alpha0`` (alpha0 [1/s];
    when the whole list is omitted it is taken as 0 for every TBG task, which
    makes the δ-residual an upper bound), and ``gain_windows`` (per task, the
    windows (t0, tf, alpha0, delta) the gain used; default: the configured one).
    """

    def __init__(
        self,
        *,
        t: Any,
        q: Any,
        qdot: Any,
        robot_names: Sequence[str],
        pose: Any = None,
        tasks: Optional[Sequence[TaskRecord]] = None,
        task_names: Optional[Sequence[str]] = None,
        task_levels: Optional[Sequence[int]] = None,
        task_kinds: Optional[Sequence[str]] = None,
        task_robots: Optional[Sequence[Sequence[str]]] = None,
        task_error: Optional[Mapping[str, Any]] = None,
        activation: Any = None,
        gain: Any = None,
        tbg_tf: Optional[Sequence[Optional[float]]] = None,
        tbg_t0: Optional[Sequence[Optional[float]]] = None,
        delta: Optional[Sequence[Optional[float]]] = None,
        tbg_alpha0: Optional[Sequence[Optional[float]]] = None,
        gain_windows: Optional[Sequence[Sequence[Sequence[float]]]] = None,
        obstacle_names: Optional[Sequence[str]] = None,
        obstacle_position: Any = None,
        obstacle_safety: Any = None,
        step_wall_time: Any = None,
        solve_count: Any = None,
        radius: Any = None,
        saturated: Any = None,
        scenario: Optional[Mapping[str, Any]] = None,
        geometry: Optional[Mapping[str, Any]] = None,
        pair_safety: Optional[Sequence[Mapping[str, Any]]] = None,
        extra: Optional[Mapping[str, Any]] = None,
        extra_summary: Optional[Mapping[str, Any]] = None,
    ) -> None:
        extra_arrays = extra  # (the name `extra` is reused below)
        # --- time and robots -------------------------------------------------
        self.t = _float_array("t", t, (None,), "(K,)")
        K = self.t.shape[0]
        if K < 1:
            raise ShapeError("t: expected at least one sample, got shape (0,)")
        if not np.all(np.isfinite(self.t)):
            raise InvalidArgumentError("t: times must be finite")
        if K > 1 and not np.all(np.diff(self.t) > 0):
            raise InvalidArgumentError("t: times must be strictly increasing")

        self.robot_names = _name_list("robot_names", robot_names)
        N = len(self.robot_names)
        if N < 1:
            raise InvalidArgumentError("robot_names: expected at least one robot")
        self.q = _float_array("q", q, (K, N, 2), "(K, N, 2)")
        self.qdot = _float_array("qdot", qdot, (K, N, 2), "(K, N, 2)")
        if pose is None:
            pose_arr = np.full((K, N, 3), np.nan)
            pose_arr[:, :, :2] = self.q
            pose = pose_arr
        self.pose = _float_array("pose", pose, (K, N, 3), "(K, N, 3)")

        # --- tasks, obstacles, timing, bodies, descriptions -------------------
        self._init_tasks(K, tasks, task_names, task_levels, task_kinds, task_robots, task_error, activation, gain,
                         tbg_tf, tbg_t0, delta, tbg_alpha0, gain_windows)
        self._init_obstacles(K, obstacle_names, obstacle_position, obstacle_safety)
        self._init_rest(K, N, step_wall_time, solve_count, radius, saturated, scenario, geometry, pair_safety,
                        extra_arrays, extra_summary)

    def _init_tasks(self, K: int, tasks: Any, task_names: Any, task_levels: Any, task_kinds: Any,
                    task_robots: Any, task_error: Any, activation: Any, gain: Any, tbg_tf: Any, tbg_t0: Any,
                    delta: Any, tbg_alpha0: Any, gain_windows: Any) -> None:
        """The per-task fields of __init__ (records or parallel lists), validated into ``self.tasks``."""
        if tasks is not None:
            given = [task_names, task_levels, task_kinds, task_robots, task_error, activation, gain, tbg_tf,
                     tbg_t0, delta, tbg_alpha0, gain_windows]
            if any(v is not None for v in given):
                raise InvalidArgumentError("tasks: give the task records or the per-task fields, not both")
            records = list(tasks)
            task_names = [r.name for r in records]
            task_levels = [r.level for r in records]
            task_kinds = [r.kind for r in records]
            task_robots = [list(r.robots) for r in records]
            task_error = {r.name: r.error for r in records}
            activation = np.stack([np.asarray(r.activation, dtype=float) for r in records], axis=1) \
                if records else None
            gain = np.stack([np.asarray(r.gain, dtype=float) for r in records], axis=1) if records else None
            tbg_t0 = [r.tbg.t0 if r.tbg else None for r in records]
            tbg_tf = [r.tbg.tf if r.tbg else None for r in records]
            delta = [r.tbg.delta if r.tbg else None for r in records]
            tbg_alpha0 = [r.tbg.alpha0 if r.tbg else None for r in records]
            gain_windows = [list(r.gain_windows) for r in records]
        names = _name_list("task_names", task_names)
        T = len(names)

        def per_task(field: str, value: Any, default: Any) -> list:
            if value is None:
                if T and default is _REQUIRED:
                    raise InvalidArgumentError(f"{field}: required when tasks are given (T = {T})")
                return [default] * T
            value = list(value)
            if len(value) != T:
                raise ShapeError(f"{field}: expected one entry per task (T = {T}), got {len(value)}")
            return value

        levels = per_task("task_levels", task_levels, _REQUIRED)
        levels_: List[int] = []
        for name, lv in zip(names, levels):
            lvi = int(lv)
            if lvi != lv or lvi < 1:
                raise InvalidArgumentError(f"task_levels: level of task {name!r} must be an integer >= 1, got {lv!r}")
            levels_.append(lvi)
        kinds = [str(k) for k in per_task("task_kinds", task_kinds, "unknown")]
        robots = per_task("task_robots", task_robots, None)
        robots_: List[List[str]] = []
        for name, rs in zip(names, robots):
            rs = list(self.robot_names) if rs is None else [str(r) for r in rs]
            for r in rs:
                if r not in self.robot_names:
                    raise RobotIndexError(
                        f"task_robots: task {name!r} names unknown robot {r!r}; robots are {self.robot_names}"
                    )
            robots_.append(rs)

        task_error = {} if task_error is None else dict(task_error)
        missing = [n for n in names if n not in task_error]
        unexpected = [n for n in task_error if n not in names]
        if missing or unexpected:
            raise InvalidArgumentError(
                f"task_error: keys must be the task names; missing {missing}, unexpected {unexpected}"
            )
        errors: Dict[str, np.ndarray] = {
            n: _float_array(f"task_error[{n!r}]", task_error[n], (K, None), "(K, m)") for n in names
        }
        for n, e in errors.items():
            if e.shape[1] < 1:
                raise ShapeError(f"task_error[{n!r}]: expected shape (K, m) with m >= 1, got {e.shape}")

        act = _float_array(
            "activation", np.ones((K, T)) if activation is None else activation, (K, T), "(K, T)"
        )
        if np.any(~np.isfinite(act)) or np.any(act < -1e-9) or np.any(act > 1 + 1e-9):
            raise InvalidArgumentError("activation: values must be finite and within [0, 1]")
        gmat = _float_array("gain", np.full((K, T), np.nan) if gain is None else gain, (K, T), "(K, T)")

        tbg_tf_ = _optional_floats("tbg_tf", tbg_tf, T)
        tbg_t0_ = _optional_floats("tbg_t0", tbg_t0, T)
        delta_ = _optional_floats("delta", delta, T)
        if tbg_alpha0 is None:
            tbg_alpha0_ = [0.0 if tf is not None else None for tf in tbg_tf_]
        else:
            tbg_alpha0_ = _optional_floats("tbg_alpha0", tbg_alpha0, T)
        for i, name in enumerate(names):
            tf, t0, d, a0 = tbg_tf_[i], tbg_t0_[i], delta_[i], tbg_alpha0_[i]
            if tf is not None:
                if t0 is None:
                    raise InvalidArgumentError(f"tbg_t0: task {name!r} has tf = {tf} but no t0")
                if not tf > t0:
                    raise InvalidArgumentError(f"tbg_tf: task {name!r} needs tf > t0, got t0 = {t0}, tf = {tf}")
            if d is not None and not d > 0:
                raise InvalidArgumentError(f"delta: task {name!r} needs delta > 0, got {d}")
            if a0 is not None and a0 < 0:
                raise InvalidArgumentError(f"tbg_alpha0: task {name!r} needs alpha0 >= 0, got {a0}")

        # the configured window of a task with tf, t0 and delta (a result may give tf without delta: no record window)
        configured = [GainWindow(t0, tf, a0 or 0.0, d) if tf is not None and t0 is not None and d is not None
                      else None for t0, tf, a0, d in zip(tbg_t0_, tbg_tf_, tbg_alpha0_, delta_)]
        self._tbg = (tuple(tbg_t0_), tuple(tbg_tf_), tuple(delta_), tuple(tbg_alpha0_))
        used: List[Tuple[GainWindow, ...]]
        if gain_windows is None:
            used = [(w,) if w is not None else () for w in configured]
        else:
            used = _windows("gain_windows", list(gain_windows), names)
        self._activation, self._gain = act, gmat
        self.tasks: Tuple[TaskRecord, ...] = tuple(
            TaskRecord(name, levels_[i], kinds[i], tuple(robots_[i]), errors[name], act[:, i], gmat[:, i],
                       configured[i], used[i])
            for i, name in enumerate(names))
        self._index = {r.name: i for i, r in enumerate(self.tasks)}

    def _init_obstacles(self, K: int, obstacle_names: Any, obstacle_position: Any, obstacle_safety: Any) -> None:
        """The obstacle fields of __init__, validated."""
        self.obstacle_names = _name_list("obstacle_names", obstacle_names)
        O = len(self.obstacle_names)  # noqa: E741  (K, N, T, O: the array dimensions of the docs)
        self.obstacle_position = _float_array(
            "obstacle_position",
            np.zeros((K, O, 2)) if obstacle_position is None else obstacle_position,
            (K, O, 2),
            "(K, O, 2)",
        )
        self.obstacle_safety = _float_array(
            "obstacle_safety", np.zeros(O) if obstacle_safety is None else obstacle_safety, (O,), "(O,)"
        )

    def _init_rest(self, K: int, N: int, step_wall_time: Any, solve_count: Any, radius: Any, saturated: Any,
                   scenario: Any, geometry: Any, pair_safety: Any, extra_arrays: Any, extra_summary: Any) -> None:
        """Timing, bodies, saturation counts, descriptions and extra arrays of __init__, validated."""
        # --- timing ------------------------------------------------------------
        self.step_wall_time = _float_array(
            "step_wall_time", np.full(K, np.nan) if step_wall_time is None else step_wall_time, (K,), "(K,)"
        )
        sc = np.zeros(K, dtype=np.int64) if solve_count is None else np.asarray(solve_count)
        _check_shape("solve_count", sc, (K,), "(K,)")
        if sc.size and not np.issubdtype(sc.dtype, np.integer):
            if not np.all(np.equal(np.mod(sc, 1), 0)):
                raise InvalidArgumentError("solve_count: expected integer counts")
        self.solve_count = np.array(sc, dtype=np.int64, copy=True)
        self.solve_count.setflags(write=False)

        # --- bodies and the simulator's last-resort saturation -----------------
        self.radius = _float_array("radius", np.zeros(N) if radius is None else radius, (N,), "(N,)")
        if np.any(~np.isfinite(self.radius)) or np.any(self.radius < 0):
            raise InvalidArgumentError("radius: body radii must be finite and >= 0 [m]")
        sat = np.zeros(K, dtype=np.int64) if saturated is None else np.asarray(saturated)
        _check_shape("saturated", sat, (K,), "(K,)")
        self.saturated = np.array(sat, dtype=np.int64, copy=True)
        self.saturated.setflags(write=False)

        # --- descriptions ----------------------------------------------------
        self.scenario = None if scenario is None else _jsonable(scenario, "scenario")
        self.geometry = _normalize_geometry(geometry, self.robot_names)
        self.pair_safety = _pair_safety(pair_safety, self.robot_names)
        # --- extra per-sample arrays (e.g. a lab run's wheel speeds and latencies) ----------
        self.extra: Dict[str, np.ndarray] = {}
        for key, value in (extra_arrays or {}).items():
            if not (isinstance(key, str) and key.isidentifier()):
                raise InvalidArgumentError(f"extra: array names must be identifiers, got {key!r}")
            arr = np.array(value, copy=True)
            if arr.dtype.kind not in "biuf" or arr.ndim < 1 or arr.shape[0] != K:
                raise ShapeError(f"extra[{key!r}]: expected a numeric array of shape (K, ...) with K = {K}, "
                                 f"got {arr.dtype} {tuple(arr.shape)}")
            arr.setflags(write=False)
            self.extra[key] = arr
        self.extra_summary = {} if extra_summary is None else _jsonable(extra_summary, "extra_summary")
        self._summary: Optional[str] = None  # the summary as JSON text, once computed
        self._half_step: Optional[float] = None


    # ------------------------------------------------------------------ tasks
    def task(self, name: str) -> TaskRecord:
        """The record of the named task."""
        if name not in self._index:
            raise InvalidArgumentError(f"unknown task {name!r}; tasks are {self.task_names}")
        return self.tasks[self._index[name]]

    @property
    def task_names(self) -> List[str]:
        """The tasks' names, in the order of :attr:`tasks`."""
        return [r.name for r in self.tasks]

    @property
    def task_levels(self) -> List[int]:
        """Each task's priority level (1 = highest)."""
        return [r.level for r in self.tasks]

    @property
    def task_kinds(self) -> List[str]:
        """Each task's kind (``goal``, ``circle``, ...)."""
        return [r.kind for r in self.tasks]

    @property
    def task_robots(self) -> List[List[str]]:
        """Each task's robots."""
        return [list(r.robots) for r in self.tasks]

    @property
    def task_error(self) -> Dict[str, np.ndarray]:
        """Task name -> error (K, m)."""
        return {r.name: r.error for r in self.tasks}

    @property
    def activation(self) -> np.ndarray:
        """(K, T) activations, the tasks' columns side by side."""
        return self._activation

    @property
    def gain(self) -> np.ndarray:
        """(K, T) gains alpha(t) [1/s]."""
        return self._gain

    @property
    def tbg_t0(self) -> List[Optional[float]]:
        """Each task's configured TBG start t0 [s] (None without a TBG gain)."""
        return list(self._tbg[0])

    @property
    def tbg_tf(self) -> List[Optional[float]]:
        """Each task's configured TBG convergence time tf [s] (None without a TBG gain)."""
        return list(self._tbg[1])

    @property
    def delta(self) -> List[Optional[float]]:
        """Each task's TBG residual parameter δ (None without a TBG gain)."""
        return list(self._tbg[2])

    @property
    def tbg_alpha0(self) -> List[Optional[float]]:
        """Each task's TBG constant part α0 [1/s] (None without a TBG gain)."""
        return list(self._tbg[3])

    # ------------------------------------------------------------------ sizes
    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.t.shape[0])

    @property
    def n_robots(self) -> int:
        """Number of robots N."""
        return len(self.robot_names)

    @property
    def n_tasks(self) -> int:
        """Number of tasks (expanded: one per robot for per-robot kinds)."""
        return len(self.task_names)

    @property
    def levels(self) -> List[int]:
        """The distinct task levels, highest priority (1) first."""
        return sorted(set(self.task_levels))

    def error_norm(self, task: str) -> np.ndarray:
        """‖e(t)‖ of the named task, shape (K,)."""
        return self.task(task).error_norm()

    def is_tbg(self, index: int) -> bool:
        """Whether task ``index`` has a prescribed-time (TBG) gain."""
        return self.tbg_tf[index] is not None

    def tbg_residual(self, index: int, norm: Optional[np.ndarray] = None) -> Optional[float]:
        """Predicted error norm at tf: ‖e(t0)‖·exp(−α0·T)·δ/(1+δ), or None.

        ‖e(t0)‖ is the error norm at the sample nearest t0 (the first sample
        where the task is active if that one is not finite).
        """
        tf, t0, d, a0 = self._tbg[1][index], self._tbg[0][index], self._tbg[2][index], self._tbg[3][index]
        if tf is None or t0 is None or d is None:
            return None
        if norm is None:
            norm = self.tasks[index].error_norm()
        e0 = float(norm[_nearest_index(self.t, t0)])
        if not math.isfinite(e0):
            e0 = float(norm[self._start_index(index)])
        if not math.isfinite(e0):
            return None
        return e0 * _core.TBG(t0, tf, a0 or 0.0, d).residual_ratio

    def _start_index(self, index: int) -> int:
        active = np.nonzero(self.activation[:, index] > 0)[0]
        return int(active[0]) if active.size else 0

    def _tf_index(self, index: int) -> Optional[int]:
        tf = self._tbg[1][index]
        if tf is None:
            return None
        # A tf outside the simulated interval has no sample "at tf".
        if self._half_step is None:
            self._half_step = 0.5 * float(np.median(np.diff(self.t))) if self.n_samples > 1 else 0.0
        half = self._half_step
        if tf < self.t[0] - half or tf > self.t[-1] + half:
            return None
        return _nearest_index(self.t, tf)

    # ---------------------------------------------------------------- summary
    @property
    def summary(self) -> Dict[str, Any]:
        """JSON-able dict of the numbers that check the paper's claims.

        Keys: ``tasks`` (per task: level, kind, robots, t0/tf/delta/alpha0,
        ``error_start`` with ``t_start`` — first active sample —,
        ``error_at_tf`` with ``t_at_tf`` — sample nearest tf, null without tf
        or when tf lies outside the run —, ``error_end``, ``residual`` — the
        δ-residual, null without TBG — and ``error_at_tf_over_residual``),
        ``max_velocity_jump`` (value [m/s], time of the later sample [s],
        robot), ``obstacles`` (per obstacle: min distance and min clearance
        = distance − safety distance [m], robot and time), ``robot_pairs``
        (min distance per pair [m] and time; ``min_body_clearance``: body to
        body, centre distance of the body discs minus their radii; pairs a
        pair-avoidance task keeps apart (``pair_safety``) also carry its
        ``safety_distance`` and ``between``, ``min_clearance`` — the
        distance the task keeps (body to body for ``between: bodies``,
        between the controlled points for ``centres``) minus the safety
        distance — with ``min_clearance_time``, and
        ``safety_contact_events`` / ``_initial`` / ``_samples``: that
        clearance going negative, negative at the start, negative samples),
        ``body_contacts`` (over all pairs: ``events`` — a pair's bodies
        coming into contact —, ``initial`` — pairs in contact at the start —,
        ``samples`` in contact, the smallest clearance, its robots and time;
        obstacles carry ``min_body_clearance`` to their safety disc and
        ``body_contact_events``), ``saturation`` (how often the simulator's
        wheel saturation acted: ``robot_ticks``, ``ticks``), ``step_wall_time_us`` (median,
        p99, max, total), ``simulated_time`` [s], ``n_control_steps``,
        ``n_robots``, ``n_tasks``, ``n_levels``. Non-finite numbers are null.
        """
        if self._summary is None:
            summary = self._compute_summary()
            self._summary = json.dumps(summary)
            return summary  # the first caller gets the computed dict: nothing else refers to it
        return json.loads(self._summary)  # a fresh copy each time

    def _compute_summary(self) -> Dict[str, Any]:
        t = self.t
        tasks: Dict[str, Any] = {}
        t0s, tfs, deltas, alpha0s = self._tbg
        for i, record in enumerate(self.tasks):
            name = record.name
            norm = record.error_norm()
            k0 = self._start_index(i)
            kf = self._tf_index(i)
            residual = self.tbg_residual(i, norm)
            e_tf = None if kf is None else _finite_or_none(norm[kf])
            ratio = None
            if e_tf is not None and residual is not None and residual > 0:
                ratio = e_tf / residual
            tasks[name] = {
                "level": record.level,
                "kind": record.kind,
                "robots": list(record.robots),
                "t0": t0s[i],
                "tf": tfs[i],
                "delta": deltas[i],
                "alpha0": alpha0s[i],
                "t_start": float(t[k0]),
                "error_start": _finite_or_none(norm[k0]),
                "t_at_tf": None if kf is None else float(t[kf]),
                "error_at_tf": e_tf,
                "error_end": _finite_or_none(norm[-1]),
                "residual": residual,
                "error_at_tf_over_residual": ratio,
            }

        # velocity jumps
        jump: Dict[str, Any] = {"value": 0.0, "time": None, "robot": None}
        if self.n_samples > 1:
            dv = np.linalg.norm(np.diff(self.qdot, axis=0), axis=2)  # (K-1, N)
            if np.any(np.isfinite(dv)):
                k, i = (int(x) for x in np.unravel_index(int(np.nanargmax(dv)), dv.shape))
                jump = {"value": float(dv[k, i]), "time": float(t[k + 1]), "robot": self.robot_names[i]}

        # obstacles
        obstacles: Dict[str, Any] = {}
        for o, name in enumerate(self.obstacle_names):
            d = np.linalg.norm(self.q - self.obstacle_position[:, o, None, :], axis=2)  # (K, N)
            ds = float(self.obstacle_safety[o])
            if np.any(np.isfinite(d)):
                k, i = (int(x) for x in np.unravel_index(int(np.nanargmin(d)), d.shape))
                obstacles[name] = {
                    "safety_distance": ds,
                    "min_distance": float(d[k, i]),
                    "min_clearance": float(d[k, i]) - ds,
                    "robot": self.robot_names[i],
                    "time": float(t[k]),
                }
            else:
                obstacles[name] = {"safety_distance": ds, "min_distance": None, "min_clearance": None,
                                   "robot": None, "time": None}

        # robot pairs
        pairs: List[Dict[str, Any]] = []
        N = self.n_robots
        body = self.pose[:, :, :2]  # body centres: axle centres of unicycles, the robots otherwise
        contacts: Dict[str, Any] = {"events": 0, "initial": 0, "samples": 0, "min_clearance": None, "robots": None,
                    "time": None}
        for i in range(N - 1):
            d = np.linalg.norm(self.q[:, i + 1:, :] - self.q[:, i, None, :], axis=2)  # (K, N-i-1)
            c = (np.linalg.norm(body[:, i + 1:, :] - body[:, i, None, :], axis=2)
                 - self.radius[i] - self.radius[i + 1:][None, :])
            for jj in range(d.shape[1]):
                col = d[:, jj]
                other = self.robot_names[i + 1 + jj]
                if np.any(np.isfinite(col)):
                    k = int(np.nanargmin(col))
                    entry: Dict[str, Any] = {"min_distance": float(col[k]), "time": float(t[k])}
                else:
                    entry = {"min_distance": None, "time": None}
                cc = c[:, jj]
                rec = clearance_record(cc)
                if rec is not None:
                    kc = rec["k"]
                    entry["min_body_clearance"] = rec["min"]
                    entry["min_body_clearance_time"] = float(t[kc])
                    contacts["samples"] += rec["samples"]
                    contacts["initial"] += rec["initial"]
                    contacts["events"] += rec["events"]
                    if contacts["min_clearance"] is None or rec["min"] < contacts["min_clearance"]:
                        contacts.update(min_clearance=rec["min"], robots=[self.robot_names[i], other],
                                        time=float(t[kc]))
                else:
                    entry["min_body_clearance"] = None
                    entry["min_body_clearance_time"] = None
                safety = self.pair_safety.get((self.robot_names[i], other))
                if safety is not None:
                    # the distance the pair-avoidance task keeps: body to body (the clearance
                    # above) for 'between: bodies', between the controlled points for 'centres'
                    ds = safety["safety_distance"]
                    dist = cc if safety["between"] == "bodies" else d[:, jj]
                    rec = clearance_record(dist - ds)
                    entry.update(safety_distance=ds, between=safety["between"],
                                 min_clearance=None if rec is None else rec["min"],
                                 min_clearance_time=None if rec is None else float(t[rec["k"]]),
                                 safety_contact_events=0 if rec is None else rec["events"],
                                 safety_contact_initial=0 if rec is None else rec["initial"],
                                 safety_contact_samples=0 if rec is None else rec["samples"])
                pairs.append({"robots": [self.robot_names[i], other], **entry})
        # bodies against the obstacles' safety discs
        for o, name in enumerate(self.obstacle_names):
            c = (np.linalg.norm(body - self.obstacle_position[:, o, None, :], axis=2)
                 - self.radius[None, :] - float(self.obstacle_safety[o]))  # (K, N)
            rec = clearance_record(c)
            if rec is not None:
                obstacles[name].update(min_body_clearance=rec["min"], body_robot=self.robot_names[rec["column"]],
                                       body_time=float(t[rec["k"]]))
                obstacles[name]["body_contact_events"] = rec["events"]
                obstacles[name]["body_contact_initial"] = rec["initial"]
            else:
                obstacles[name].update(min_body_clearance=None, body_robot=None, body_time=None,
                                       body_contact_events=0, body_contact_initial=0)
        saturation = {"robot_ticks": int(self.saturated.sum()),
                      "ticks": int(np.count_nonzero(self.saturated))}

        swt = self.step_wall_time[np.isfinite(self.step_wall_time)] * 1e6
        timing = {
            "median": float(np.median(swt)) if swt.size else None,
            "p99": float(np.percentile(swt, 99)) if swt.size else None,
            "max": float(np.max(swt)) if swt.size else None,
            "total": float(np.sum(swt)) if swt.size else None,
        }
        return {
            "n_robots": N,
            "n_tasks": self.n_tasks,
            "n_levels": len(self.levels),
            "simulated_time": float(t[-1] - t[0]),
            "n_control_steps": self.n_samples,
            "solve_count_max": int(self.solve_count.max()) if self.n_samples else 0,
            "tasks": tasks,
            "max_velocity_jump": jump,
            "obstacles": obstacles,
            "robot_pairs": pairs,
            "body_contacts": contacts,
            "saturation": saturation,
            "step_wall_time_us": timing,
            **{k: _json_copy(v, ("extra_summary", k)) for k, v in self.extra_summary.items()
               if k not in _SUMMARY_KEYS},
        }

    # ---------------------------------------------------------------- files
    def meta(self) -> Dict[str, Any]:
        """The metadata block stored in ``summary.json`` under ``meta``."""
        return {
            "format": RESULT_FORMAT,
            "version": RESULT_FORMAT_VERSION,
            "robot_names": list(self.robot_names),
            "task_names": list(self.task_names),
            "task_levels": list(self.task_levels),
            "task_kinds": list(self.task_kinds),
            "task_robots": [list(r) for r in self.task_robots],
            "tbg_t0": list(self.tbg_t0),
            "tbg_tf": list(self.tbg_tf),
            "delta": list(self.delta),
            "tbg_alpha0": list(self.tbg_alpha0),
            "gain_windows": [[list(w) for w in r.gain_windows] for r in self.tasks],
            "obstacle_names": list(self.obstacle_names),
            "pair_safety": [dict(v) for v in self.pair_safety.values()],
            "geometry": json.loads(json.dumps(self.geometry)),
            "scenario": json.loads(json.dumps(self.scenario)),
            "extra_summary_keys": sorted(k for k in self.extra_summary if k not in _SUMMARY_KEYS),
        }

    def _arrays(self) -> Dict[str, np.ndarray]:
        arrays: Dict[str, np.ndarray] = {
            "t": self.t,
            "q": self.q,
            "qdot": self.qdot,
            "pose": self.pose,
            "activation": self.activation,
            "gain": self.gain,
            "step_wall_time": self.step_wall_time,
            "solve_count": self.solve_count,
            "radius": self.radius,
            "saturated": self.saturated,
            "obstacle_position": self.obstacle_position,
            "obstacle_safety": self.obstacle_safety,
            "robot_names": np.array(self.robot_names, dtype=np.str_),
            "task_names": np.array(self.task_names, dtype=np.str_),
            "task_kinds": np.array(self.task_kinds, dtype=np.str_),
            "obstacle_names": np.array(self.obstacle_names, dtype=np.str_),
        }
        for name in self.task_names:
            arrays[_ERROR_PREFIX + name] = self.task_error[name]
        for name, value in self.extra.items():
            arrays[_EXTRA_PREFIX + name] = value
        return arrays

    def write_files(self, directory: os.PathLike, *, csv: bool = False) -> List[Path]:
        """Write the result files into an existing ``directory`` (not atomic).

        Use :meth:`save` unless you manage atomicity yourself, e.g. with
        :func:`atomic_directory`. Returns the written paths.
        """
        directory = Path(directory)
        npz_path = directory / TRAJECTORY_FILE
        np.savez(npz_path, **self._arrays())  # type: ignore[arg-type]  # numpy's stub: **kwds typed as allow_pickle
        paths = [npz_path]
        doc = dict(self.summary)
        doc["meta"] = self.meta()
        summary_path = directory / SUMMARY_FILE
        with open(summary_path, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2, allow_nan=False)
            fh.write("\n")
        paths.append(summary_path)
        if csv:  # the columns: teamstack.results.table
            from .table import write_csv

            csv_path = directory / CSV_FILE
            write_csv(self, csv_path)
            paths.append(csv_path)
        return paths

    def save(self, directory: os.PathLike, *, csv: bool = False, force: bool = False) -> Path:
        """Write the result to ``directory`` and return its path.

        The files are written into a temporary directory and committed only
        when complete (:func:`teamstack.results.output.output_directory`):
        a previous result in ``directory`` is replaced, files teamstack did
        not write are never touched, and on failure nothing changes.
        A non-empty ``directory`` that teamstack did not write is refused
        (:class:`~teamstack.errors.OutputPathError`) unless ``force``, which
        writes the result next to the files already there.
        """
        directory = Path(directory)
        with output_directory(directory, replace=True, force=force) as tmp:
            self.write_files(tmp, csv=csv)
        return directory

    def __repr__(self) -> str:
        return (
            f"SimulationResult({self.n_robots} robots, {self.n_tasks} tasks, "
            f"{self.n_samples} samples, t = [{self.t[0]:g}, {self.t[-1]:g}] s)"
        )


_REQUIRED = object()


def atomic_directory(directory: os.PathLike, *, force: bool = False) -> ContextManager[Path]:
    """Context manager yielding a temporary directory whose files become the
    new content of ``directory`` (a complete result) when the block completes
    without an exception: ``output_directory(directory, replace=True)``, see
    :mod:`teamstack.results.output` (nothing the user wrote is ever touched)."""
    return output_directory(directory, replace=True, force=force)


def load_result(directory: os.PathLike) -> SimulationResult:
    """Read a result directory written by :meth:`SimulationResult.save`.

    Raises :class:`ResultNotFoundError` when the directory or one of its
    files is missing and :class:`teamstack.errors.InvalidArgumentError`
    when their content is not a teamstack result.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultNotFoundError(f"{directory}: no such result directory")
    npz_path = directory / TRAJECTORY_FILE
    summary_path = directory / SUMMARY_FILE
    for p in (npz_path, summary_path):
        if not p.is_file():
            raise ResultNotFoundError(f"{p}: missing; not a teamstack result directory (expected "
                                      f"{TRAJECTORY_FILE} and {SUMMARY_FILE})")
    try:
        with open(summary_path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError) as exc:
        raise InvalidArgumentError(f"{summary_path}: cannot read: {exc}") from None
    meta = doc.get("meta") if isinstance(doc, dict) else None
    if not isinstance(meta, dict) or meta.get("format") != RESULT_FORMAT:
        raise InvalidArgumentError(f"{summary_path}: not a teamstack result summary (no meta.format = "
                                   f"{RESULT_FORMAT!r})")
    version = meta.get("version")
    if version != RESULT_FORMAT_VERSION:
        raise InvalidArgumentError(f"{summary_path}: result format version {version!r} is not supported "
                                   f"(this teamstack reads version {RESULT_FORMAT_VERSION})")
    if npz_path.stat().st_size == 0:
        raise InvalidArgumentError(f"{npz_path}: empty file; the result is corrupted (run the scenario again)")
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # truncated or bit-flipped: BadZipFile, EOFError, zlib/struct errors, ValueError...
        raise InvalidArgumentError(f"{npz_path}: cannot read, the file is corrupted or truncated "
                                   f"({type(exc).__name__}: {exc}); run the scenario again") from None

    def arr(key: str) -> np.ndarray:
        if key not in arrays:
            raise InvalidArgumentError(f"{npz_path}: missing array {key!r}")
        return arrays[key]

    try:
        task_names = [str(s) for s in arr("task_names")]
        if task_names != list(meta.get("task_names", [])):
            raise InvalidArgumentError(f"task names differ between {TRAJECTORY_FILE} and {SUMMARY_FILE}")
        return _result_from_files(arr, meta, task_names, arrays.get,
                                  extra_keys=[k for k in arrays if k.startswith(_EXTRA_PREFIX)], summary=doc)
    except TeamstackError as exc:  # an array or a meta field of the wrong shape or value: name the result
        message = f"{directory}: not a valid teamstack result: {exc}"
        try:
            named = type(exc)(message)
        except Exception:
            named = InvalidArgumentError(message)
        raise named from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
        raise InvalidArgumentError(f"{summary_path}: malformed meta block: {exc!r}") from None


def _result_from_files(arr: Callable[[str], np.ndarray], meta: Dict[str, Any], task_names: List[str],
                       optional: Callable[[str], Optional[np.ndarray]] = lambda key: None,
                       extra_keys: Sequence[str] = (), summary: Optional[Mapping[str, Any]] = None
                       ) -> SimulationResult:
    # optional(key): an array that results written by earlier versions lack (None then)
    summary = summary or {}
    return SimulationResult(
        t=arr("t"),
        q=arr("q"),
        qdot=arr("qdot"),
        pose=arr("pose"),
        robot_names=[str(s) for s in arr("robot_names")],
        task_names=task_names,
        task_levels=meta["task_levels"],
        task_kinds=[str(s) for s in arr("task_kinds")],
        task_robots=meta["task_robots"],
        task_error={n: arr(_ERROR_PREFIX + n) for n in task_names},
        activation=arr("activation"),
        gain=arr("gain"),
        tbg_tf=meta["tbg_tf"],
        tbg_t0=meta["tbg_t0"],
        delta=meta["delta"],
        tbg_alpha0=meta["tbg_alpha0"],
        gain_windows=meta.get("gain_windows"),  # results written before the windows were logged: none
        obstacle_names=[str(s) for s in arr("obstacle_names")],
        obstacle_position=arr("obstacle_position"),
        obstacle_safety=arr("obstacle_safety"),
        step_wall_time=arr("step_wall_time"),
        solve_count=arr("solve_count"),
        radius=optional("radius"),
        saturated=optional("saturated"),
        scenario=meta.get("scenario"),
        geometry=meta.get("geometry"),
        pair_safety=meta.get("pair_safety"),
        extra={k[len(_EXTRA_PREFIX):]: arr(k) for k in extra_keys},
        extra_summary={k: summary[k] for k in meta.get("extra_summary_keys", []) if k in summary},
    )
