"""Closed-loop simulation of a scenario: the scenario's stack is built into a
:class:`teamstack.Controller` (the same object used online) and run in the C++
simulator against the robot models, at the scenario's control rate.

>>> import teamstack as ts
>>> result = ts.simulate(ts.load_scenario("exp1"))   # doctest: +SKIP
>>> result.summary["tasks"]["goal_R1"]["error_at_tf"]  # doctest: +SKIP
"""

from __future__ import annotations

import os
import re
from typing import Callable, List, Optional, Sequence, Tuple, Union

import numpy as np

from .. import _core
from ..errors import NumericalError
from ..results.store import GainWindow, SimulationResult, TaskRecord
from ..scenario.loader import EventSpec, ObstacleSpec, RobotSpec, Scenario, TaskSpec, load_scenario
from ..scenario.registry import GAINS, ROBOT_MODELS, TASK_KINDS, geometry

__all__ = ["simulate", "build_controller", "robot_params", "pair_safety", "StepEditor"]


def _obstacle_track(spec: ObstacleSpec, t: np.ndarray) -> np.ndarray:
    """Obstacle centre at each time of t, (K, 2)."""
    return np.asarray(spec.path().positions(np.asarray(t, dtype=float)))


def robot_params(spec: RobotSpec) -> _core.RobotParams:
    """The C++ robot model of a scenario robot (built by its model's registry entry)."""
    return ROBOT_MODELS[spec.model].make(spec)


def footprint(spec: RobotSpec) -> float:
    """Radius [m] of the disc about a robot's controlled point that contains its body."""
    return robot_params(spec).footprint_radius


def _gain(task: TaskSpec) -> _core.Gain:
    return GAINS[task.gain.type].make(task.gain)


def _task(scenario: Scenario, task: TaskSpec) -> _core.Task:
    idx = [scenario.robot_index(r) for r in task.robots]
    return TASK_KINDS[task.kind].make(task, scenario, idx)


def build_controller(scenario: Scenario) -> Tuple[_core.Controller, List[_core.RobotParams], np.ndarray]:
    """The scenario's controller, robot models and initial poses (N, 3).

    Scenario levels (1 = highest; they need not be contiguous) map to controller levels 1, 2, ... in order.
    """
    ctrl = _core.Controller(len(scenario.robots), transition_cap=scenario.simulation.transition_cap)
    level_index = {}
    for lv in sorted(scenario.levels, key=lambda spec: spec.level):
        level_index[lv.level] = ctrl.add_level(damping=lv.damping)
    # tasks that give way to triggers are added after them
    for task in sorted(scenario.tasks, key=lambda tk: bool(getattr(tk, "yield_to", ()))):
        act, tr = task.activation, task.transition
        policy, start, end, distance = "always", None, None, None
        if act.mode == "window":
            policy, start, end = "window", act.start, act.end
        elif act.mode == "trigger":
            assert act.policy is not None  # the loader sets it for a trigger
            policy, distance = act.policy, act.activation_distance
        ctrl.add_task(_task(scenario, task), level_index[task.level], gain=_gain(task), policy=policy, start=start,
                      end=end, shape=tr.shape, duration=tr.duration, activation_distance=distance,
                      yield_to=list(getattr(task, "yield_to", ())), rejoin_time=getattr(task, "rejoin_time", None),
                      barrier=task.barrier)
    robots = [robot_params(r) for r in scenario.robots]
    for i, (spec, params) in enumerate(zip(scenario.robots, robots)):
        if spec.limits is not None:
            lim = spec.limits
            ctrl.set_limits(_core.RobotLimits(max_speed=lim.max_speed, max_acceleration=lim.max_acceleration,
                                              shape=lim.shape, sides=lim.sides, wheels=lim.wheels), i)
            ctrl.set_robot_model(params, i)
    poses = np.array([r.pose for r in scenario.robots], dtype=float)
    return ctrl, robots, poses


def _geometry(scenario: Scenario) -> dict:
    """What the plots draw, from each task kind's geometry hook (registry ``meta["geometry"]``)."""
    circles: List[dict] = []
    targets: List[dict] = []
    formation: List[dict] = []
    mean_target = None
    shapes = [geometry(task) for task in scenario.tasks]
    for task, g in zip(scenario.tasks, shapes):
        if "circle" in g:  # each circle once, with the tasks that share it
            same = [c for c in circles if (c["center"], c["radius"]) == (g["circle"]["center"], g["circle"]["radius"])]
            if same:
                same[0]["tasks"].append(task.name)
            else:
                circles.append({**g["circle"], "tasks": [task.name]})
        if "target" in g:
            targets.append({**g["target"], "task": task.name})
        if "mean_target" in g:
            mean_target = g["mean_target"]
    for g in shapes:
        if "formation" in g and mean_target is not None:
            formation.append({"center": mean_target, **g["formation"]})
    return {"circles": circles, "targets": targets, "mean_target": mean_target, "formation": formation}


def pair_safety(tasks: Sequence[TaskSpec]) -> List[dict]:
    """The robot pairs that pair-avoidance tasks keep apart, for the result's summary
    (``SimulationResult(pair_safety=...)``): robots, safety distance and ``between``."""
    return [{"robots": [a, b], "safety_distance": float(tk.params["safety_distance"]),
             "between": tk.params.get("between", "bodies")}
            for tk in tasks if tk.kind == "pair_avoidance"
            for i, a in enumerate(tk.robots) for b in tk.robots[i + 1:]]  # a set: every pair of its robots


def _meta(scenario: Scenario) -> dict:
    """The scenario as stored with its results: the file format, plus the names of its variants."""
    out = scenario.to_dict()
    if scenario.variants:
        out["variants"] = [{"name": n, "description": d} for n, d, _ in scenario.variants]
    return out


class StepEditor:
    """What a per-step callback may do with the running controller: edit the stack.

    ``simulate(..., on_step=f)`` calls ``f(t, editor)`` at every control tick,
    before the controller's step at time ``t`` [s]: between two steps, where
    edits are safe. The editor offers the controller's edits at the current
    time (:meth:`insert`, :meth:`remove`, :meth:`swap`) and its read-only
    state (:meth:`status`, :attr:`task_names`, :meth:`has_task`,
    :meth:`error`); it cannot step, reset or clear the controller. Tasks a
    callback inserts act on the robots but are not in the result's per-task
    records (only the scenario's tasks and the tasks of its ``events`` are).
    """

    def __init__(self, controller: _core.Controller) -> None:
        self._ctrl = controller
        self.t = 0.0

    def insert(self, task: _core.Task, level: int, *, gain: Optional[_core.Gain] = None, duration: float = 0.0,
               shape: str = "cosine", new_level: bool = False) -> None:
        """Insert ``task`` on ``level`` (1 = highest) now, ramping in over ``duration`` [s]."""
        self._ctrl.insert(task, level, self.t, gain=gain, duration=duration, shape=shape, new_level=new_level)

    def remove(self, name: str, *, duration: float = 0.0, shape: str = "cosine") -> None:
        """Remove task ``name`` now, ramping out over ``duration`` [s]."""
        self._ctrl.remove(name, self.t, duration=duration, shape=shape)

    def swap(self, a: str, b: str, *, duration: float = 0.0, shape: str = "cosine") -> None:
        """Exchange the priorities of tasks ``a`` and ``b`` now, over ``duration`` [s]."""
        self._ctrl.swap(a, b, self.t, duration=duration, shape=shape)

    def has_task(self, name: str) -> bool:
        return self._ctrl.has_task(name)

    @property
    def task_names(self) -> list:
        return self._ctrl.task_names

    @property
    def num_levels(self) -> int:
        return self._ctrl.num_levels

    def status(self) -> list:
        """Per-task state at the last step, in priority order."""
        return self._ctrl.status()

    def error(self, name: str) -> np.ndarray:
        return self._ctrl.error(name)


def _apply_event(ctrl: _core.Controller, event: EventSpec, t: float, built: dict, scenario: Scenario) -> None:
    """Apply one scenario event to the controller at tick ``t``."""
    shape = event.shape if event.shape != "abrupt" else "cosine"
    duration = 0.0 if event.shape == "abrupt" else event.duration
    if event.edit == "swap":
        ctrl.swap(event.tasks[0], event.tasks[1], t, duration=duration, shape=shape)
    elif event.edit == "remove":
        ctrl.remove(event.tasks[0], t, duration=duration, shape=shape)
    else:
        levels = {st.name: st.level for st in ctrl.status() if not st.leaving}
        anchors = [levels[n] for n in event.anchor if n in levels]
        level, new_level = (anchors[0], False) if anchors else (ctrl.num_levels + 1, True)
        for spec in event.insert:
            ctrl.insert(built[spec.name], level, t, gain=_gain(spec), duration=duration, shape=shape,
                        new_level=new_level)
            if new_level:
                ctrl.set_damping(level, spec.damping)
            new_level = False


def simulate(scenario: Union[Scenario, str, os.PathLike], *, progress: Optional[Callable[[float], object]] = None,
             on_step: Optional[Callable[[float, StepEditor], object]] = None) -> SimulationResult:
    """Run a scenario (a :class:`~teamstack.scenario.Scenario`, a path or a bundled name).

    The scenario's ``events`` (swap, remove, insert at given times) are
    applied at the first control tick at or after their time.

    Parameters
    ----------
    progress : callable ``progress(fraction)``, optional
        Called about every 1 % of the run with the fraction done; returning
        ``False`` stops the run early.
    on_step : callable ``on_step(t, editor)``, optional
        Called at every control tick before the controller's step, with a
        :class:`StepEditor` to edit the stack from Python (after the
        scenario's events of that tick).

    Returns
    -------
    SimulationResult
        Sampled at the control rate: ``.t`` (K,), ``.q`` (K, N, 2), ``.qdot``
        (K, N, 2), ``.pose`` (K, N, 3), per-task errors and activations, and
        ``.summary`` / ``.save(dir)``.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    ctrl, robots, poses = build_controller(scenario)
    sim = scenario.simulation
    inserted = [spec for ev in scenario.events for spec in ev.insert]
    built = {spec.name: _task(scenario, spec) for spec in inserted}
    on_tick = None
    if scenario.events or on_step is not None:
        pending = sorted(scenario.events, key=lambda ev: ev.at)
        editor = StepEditor(ctrl)
        eps = 1e-9 * sim.control_period

        def on_tick(t: float) -> None:
            while pending and pending[0].at <= t + eps:
                _apply_event(ctrl, pending.pop(0), t, built, scenario)
            if on_step is not None:
                editor.t = t
                on_step(t, editor)

    extra = [(name, int(task.dim)) for name, task in built.items()]
    try:
        log = _core._simulate(ctrl, robots, poses, sim.duration, sim.dt, sim.control_period, sim.integrator,
                              progress, on_tick, extra)
    except NumericalError as exc:  # name the robot the core reports by index
        names = [r.name for r in scenario.robots]
        message = re.sub(r"\brobot (\d+)\b",
                         lambda m: f"robot {m.group(1)} ({names[int(m.group(1))]!r})"
                         if int(m.group(1)) < len(names) else m.group(0), str(exc))
        raise NumericalError(message) from None
    t = log.t
    # results list the tasks in the scenario's order (the controller may hold them otherwise),
    # then the tasks its events insert
    specs = list(scenario.tasks) + inserted
    obstacles = scenario.obstacles
    if obstacles:
        obstacle_position = np.stack([_obstacle_track(o, t) for o in obstacles], axis=1)
    else:
        obstacle_position = np.zeros((len(t), 0, 2))
    return SimulationResult(
        t=t,
        q=log.q,
        qdot=log.qdot,
        pose=log.pose,
        robot_names=[r.name for r in scenario.robots],
        tasks=_task_records(log, specs),
        obstacle_names=[o.name for o in obstacles],
        obstacle_position=obstacle_position,
        obstacle_safety=np.array([o.safety_distance for o in obstacles], dtype=float),
        step_wall_time=log.step_wall_time,
        solve_count=log.solve_count,
        radius=np.array([r.radius for r in scenario.robots], dtype=float),
        saturated=log.saturated,
        scenario=_meta(scenario),
        geometry=_geometry(scenario),
        pair_safety=pair_safety(list(scenario.tasks) + inserted),
    )


def _task_records(log: _core.SimulationLog, specs: Sequence[TaskSpec]) -> List[TaskRecord]:
    """One record per task of ``specs`` from the core's log (which may hold the tasks in another order)."""
    logged = list(log.task_names)
    offsets = np.concatenate([[0], np.cumsum(log.task_dims)]).astype(int)
    error, activation, alpha, windows = log.error, log.activation, log.alpha, log.gain_windows
    records = []
    for spec in specs:
        j = logged.index(spec.name)
        g = spec.gain
        tbg = GainWindow(g.t0, g.tf, g.alpha0, g.delta) if g.type == "tbg" and g.t0 is not None and g.tf is not None \
            else None
        records.append(TaskRecord(spec.name, spec.level, spec.kind, tuple(spec.robots),
                                  error[:, offsets[j]:offsets[j + 1]], activation[:, j], alpha[:, j], tbg,
                                  tuple(GainWindow(*w) for w in windows[j])))
    return records
