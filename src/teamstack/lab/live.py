"""The live loop: grab → localize → ``Controller.step`` → send, at the camera's rate.

:func:`run_live` drives a team from a :class:`PoseSource` (a camera with the
:class:`~teamstack.lab.localize.Localizer`, motion capture, ROS topics, …)
through one :class:`RobotLink` per robot (an iRobot Create over its Open
Interface, another robot, or :class:`DryRunLink` which sends nothing). The
controller is the scenario's (:func:`teamstack.build_controller`) and the
point-velocity → wheel-speed mapping with its wheel limits is the
simulator's (``_core.wheel_speeds`` with the scenario's robot models).

Safety (:class:`Safety`):

* a robot whose last accepted pose is older than ``stale_frames`` frames is
  brought to a stop by ramping its wheel speeds down at ``decel`` [m/s²]
  (both wheels scaled by one factor, so it keeps its curvature while it
  slows); the controller keeps using its last measured position, and the
  result flags every such frame;
* a robot lost for more than ``lost_frames`` frames stops the team (with
  ``on_lost="stop_team"``, the default): every robot ramps down and the run
  ends; with ``on_lost="stop_robot"`` the others carry on;
* a link that fails (port gone, port not draining) ends the run: the other
  robots are sent stop at once;
* any exception, Ctrl-C or the end of the run sends stop to every robot and
  closes every link and the pose source.

The run is returned as a :class:`LiveRun` whose :attr:`LiveRun.result` is a
:class:`teamstack.SimulationResult` (measured poses, commanded velocities,
task errors and activations) with the lab's own arrays in ``extra``
(wheel speeds sent, per-stage latencies, pose status and age, dropped
frames), so ``teamstack plot`` and ``animate`` work on it unchanged.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Protocol, Sequence, Tuple, runtime_checkable

import numpy as np

from .. import _core
from ..errors import LabError
from .localize import MISSING, OK, OUTLIER, STATUS, Localizer
from .oi import RobotLinkError

__all__ = ["PoseFrame", "PoseSource", "FrameSource", "RobotLink", "CameraPoseSource", "OpenCVCamera",
           "DryRunLink", "Safety", "LiveRun", "LabError", "run_live", "STAGES"]

log = logging.getLogger("teamstack.lab")

STAGES = ("grab", "localize", "control", "send")
"""Stages of one loop iteration whose wall time is measured [s]."""


# ----------------------------------------------------------------------------
# protocols
# ----------------------------------------------------------------------------


@dataclass
class PoseFrame:
    """One measurement of the team.

    ``poses`` (N, 3): x, y [m], θ [rad] of each robot's axle centre, NaN where
    ``status`` is not OK; ``t``: time of the measurement [s] on the source's
    clock; ``index``: frame number (a gap means frames were dropped);
    ``grab`` / ``localize``: wall time of those stages [s].
    """

    t: float
    index: int
    poses: np.ndarray
    status: np.ndarray
    grab: float = 0.0
    localize: float = 0.0


@runtime_checkable
class PoseSource(Protocol):
    """Where poses come from. ``read()`` blocks until the next measurement (that is
    what paces the loop: a camera at 30 Hz gives a 30 Hz loop)."""

    def read(self) -> PoseFrame: ...

    def close(self) -> None: ...


@runtime_checkable
class FrameSource(Protocol):
    """A camera: ``grab()`` → (image, time [s], frame index)."""

    def grab(self) -> Tuple[np.ndarray, float, int]: ...

    def close(self) -> None: ...


@runtime_checkable
class RobotLink(Protocol):
    """How wheel speeds reach one robot. ``send`` must not block (no sleeps):
    it is called once per frame inside the loop; it raises
    :class:`~teamstack.lab.oi.RobotLinkError` when the robot cannot be reached."""

    name: str

    def open(self) -> None: ...

    def send(self, v_right: float, v_left: float) -> None: ...  # [m/s]

    def stop(self) -> None: ...

    def close(self) -> None: ...


class CameraPoseSource:
    """A :class:`PoseSource` from a camera (:class:`FrameSource`) and a :class:`Localizer`."""

    def __init__(self, frames: FrameSource, localizer: Localizer) -> None:
        self.frames = frames
        self.localizer = localizer
        self.names = list(localizer.names)

    def read(self) -> PoseFrame:
        start = time.perf_counter()
        image, t, index = self.frames.grab()
        grab = time.perf_counter() - start
        det = self.localizer.locate(image, t)
        return PoseFrame(t=float(t), index=int(index), poses=det.poses, status=det.status, grab=grab,
                         localize=det.seconds)

    def close(self) -> None:
        self.frames.close()


class OpenCVCamera:
    """A :class:`FrameSource` over ``cv2.VideoCapture`` (a device number or a video file).

    Frame times are the capture's timestamps when it has them (video files),
    else the monotonic clock at grab; frame indices count frames read, and for
    devices a gap of more than 1.5 periods in the clock counts as dropped frames."""

    def __init__(self, source: Any = 0, *, width: Optional[int] = None, height: Optional[int] = None,
                 fps: Optional[float] = None) -> None:
        import cv2

        self.cv2 = cv2
        self.source = source
        self.cap = cv2.VideoCapture(source)
        if not self.cap.isOpened():
            raise LabError(f"camera {source!r}: cannot open (no such device or file)")
        if width:
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, int(width))
        if height:
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, int(height))
        if fps:
            self.cap.set(cv2.CAP_PROP_FPS, float(fps))
        rate = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (rate if rate and rate > 0 else 30.0))
        self.is_file = isinstance(source, str) and not str(source).isdigit()
        self._k = -1
        self._t0: Optional[float] = None
        self._last_t: Optional[float] = None

    def grab(self) -> Tuple[np.ndarray, float, int]:
        ok, image = self.cap.read()
        if not ok:
            raise EOFError(f"camera {self.source!r}: no more frames")
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        if self.is_file:
            self._k += 1
            return image, self._k / self.fps, self._k
        t = now - self._t0
        step = 1
        if self._last_t is not None:
            step = max(1, int(round((t - self._last_t) * self.fps)))
        self._k += step
        self._last_t = t
        return image, t, self._k

    def close(self) -> None:
        self.cap.release()


class DryRunLink:
    """A :class:`RobotLink` that sends nothing and remembers what it was asked to send."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.sent: List[Tuple[float, float]] = []
        self.stopped = False
        self.last_send_time = 0.0

    def open(self) -> None:
        pass

    def send(self, v_right: float, v_left: float) -> None:
        self.sent.append((float(v_right), float(v_left)))

    def stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        pass


# ----------------------------------------------------------------------------
# configuration and the run record
# ----------------------------------------------------------------------------


@dataclass
class Safety:
    """Safety behaviour of the live loop (see the module docstring).

    ``stale_frames``: a pose older than this many frames stops that robot;
    ``lost_frames``: older than this, ``on_lost`` applies (``'stop_team'`` or
    ``'stop_robot'``); ``decel``: wheel deceleration of every stop [m/s²];
    ``acquire_frames``: frames allowed at the start until every robot is seen.
    """

    stale_frames: int = 3
    lost_frames: int = 15
    on_lost: str = "stop_team"
    decel: float = 1.0
    acquire_frames: int = 60

    def validate(self) -> None:
        if not (isinstance(self.stale_frames, int) and self.stale_frames >= 0):
            raise LabError(f"stale_frames: expected an integer >= 0, got {self.stale_frames!r}")
        if not (isinstance(self.lost_frames, int) and self.lost_frames > self.stale_frames):
            raise LabError(f"lost_frames: expected an integer > stale_frames = {self.stale_frames}, "
                           f"got {self.lost_frames!r}")
        if self.on_lost not in ("stop_team", "stop_robot"):
            raise LabError(f"on_lost: expected 'stop_team' or 'stop_robot', got {self.on_lost!r}")
        if not (math.isfinite(self.decel) and self.decel > 0):
            raise LabError(f"decel: expected a deceleration > 0 in m/s^2, got {self.decel!r}")
        if not (isinstance(self.acquire_frames, int) and self.acquire_frames >= 1):
            raise LabError(f"acquire_frames: expected an integer >= 1, got {self.acquire_frames!r}")

    def stop_time(self, period: float, speed: float) -> float:
        """Longest time [s] from a robot's last good frame until it stands still, from ``speed`` [m/s]."""
        return (self.stale_frames + 1) * period + speed / self.decel + period


@dataclass
class LiveRun:
    """What a live run did. ``status``: ``'completed'``, ``'team_stop'``,
    ``'link_failure'``, ``'interrupted'``, ``'source_ended'`` or ``'error'``;
    ``reason``: a sentence; ``events``: (time [s], robot or '', message)."""

    result: Any
    status: str
    reason: str
    events: List[Tuple[float, str, str]] = field(default_factory=list)
    stopped: Dict[str, bool] = field(default_factory=dict)  # stop sent to each robot at the end
    error: Optional[BaseException] = None


def _ramp_down(w: np.ndarray, step: float) -> np.ndarray:
    """Wheel speeds one frame closer to zero: the faster wheel slows by ``step``,
    the other by the same factor (curvature kept)."""
    peak = float(np.max(np.abs(w)))
    if peak <= step or peak == 0.0:
        return np.zeros(2)
    return w * ((peak - step) / peak)


def _percentiles(x: np.ndarray) -> Dict[str, Optional[float]]:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)] * 1e3
    if not x.size:
        return {"median_ms": None, "p99_ms": None, "max_ms": None}
    return {"median_ms": float(np.median(x)), "p99_ms": float(np.percentile(x, 99)), "max_ms": float(x.max())}


# ----------------------------------------------------------------------------
# the loop
# ----------------------------------------------------------------------------


def run_live(scenario: Any, source: PoseSource, links: Mapping[str, RobotLink], *, duration: Optional[float] = None,
             safety: Optional[Safety] = None, dry_run: bool = False, recorder: Any = None,
             on_frame: Optional[Callable[[int, float], Any]] = None, log_every: float = 1.0) -> LiveRun:
    """Run the scenario's controller on the robots until ``duration`` [s] (default: the
    scenario's ``simulation.duration``) of the source's time has passed.

    ``links``: one :class:`RobotLink` per scenario robot, by name (with
    ``dry_run=True`` missing links are :class:`DryRunLink` and no link is
    opened, sent to or stopped). ``recorder``: an object with ``write(run_state)``
    per frame and ``close()`` (e.g. :class:`teamstack.export.Ros2Recorder`).
    ``on_frame(k, t)``: called after each frame (tests use it to inject faults).
    Returns a :class:`LiveRun`; never leaves a robot without a stop command.
    """
    from ..scenario import Scenario, load_scenario

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    safety = safety or Safety()
    safety.validate()
    names = _robot_names(scenario, source)
    ordered = _ordered_links(scenario, names, links, dry_run)
    loop = _LiveLoop(scenario, source, names, ordered, duration, safety, dry_run, recorder, on_frame, log_every)
    try:
        loop.open_links()
        frame, t0 = loop.acquire()
        loop.run(frame, t0)
    except KeyboardInterrupt as exc:
        loop.end("interrupted", "interrupted (Ctrl-C): every robot stopped", exc)
    except EOFError as exc:
        loop.end("source_ended", f"pose source ended: {exc}")
    except BaseException as exc:  # noqa: BLE001 - every failure ends in stops, then propagates
        loop.fail(exc)
    finally:
        stopped = loop.stop_and_close()
    if loop.error is not None and not isinstance(loop.error, KeyboardInterrupt) and loop.status != "link_failure":
        raise loop.error  # after every robot was sent stop
    return loop.outcome(stopped)


def _robot_names(scenario: Any, source: PoseSource) -> List[str]:
    """The scenario's robot names, checked against what the live loop can drive and the source measures."""
    names = [r.name for r in scenario.robots]
    for spec in scenario.robots:
        if spec.model != "unicycle":
            raise LabError(f"robot {spec.name}: the live loop drives differential-drive robots "
                           f"(model: unicycle), not {spec.model}")
    src_names = getattr(source, "names", None)
    if src_names is not None and list(src_names) != names:
        raise LabError(f"pose source measures robots {list(src_names)}, the scenario has {names} (same order)")
    return names


def _ordered_links(scenario: Any, names: Sequence[str], links: Mapping[str, RobotLink],
                   dry_run: bool) -> List[RobotLink]:
    """One link per robot in the scenario's order (a :class:`DryRunLink` for a missing one in a dry run)."""
    by_name = dict(links)
    unknown = sorted(set(by_name) - set(names))
    if unknown:
        raise LabError(f"robot links for {unknown}: no such robots in scenario {scenario.name!r} (robots: {names})")
    missing = [n for n in names if n not in by_name]
    if missing and not dry_run:
        raise LabError(f"no robot link for {missing}: give one per robot (--robot NAME=PORT) or use dry-run")
    for n in missing:
        by_name[n] = DryRunLink(n)
    return [by_name[n] for n in names]


class _LiveLoop:
    """The state of one live run and its steps: open the links, acquire every robot,
    then per frame read → safety → control → send → record; at the end stop every
    robot, close everything and build the :class:`LiveRun`."""

    def __init__(self, scenario: Any, source: PoseSource, names: List[str], ordered: List[RobotLink],
                 duration: Optional[float], safety: Safety, dry_run: bool, recorder: Any,
                 on_frame: Optional[Callable[[int, float], Any]], log_every: float) -> None:
        from ..sim import build_controller

        self.scenario, self.source, self.names, self.ordered = scenario, source, names, ordered
        self.safety, self.dry_run, self.recorder, self.on_frame, self.log_every = (
            safety, dry_run, recorder, on_frame, log_every)
        self.N = N = len(names)
        self.ctrl, self.params, _ = build_controller(scenario)
        self.duration = float(scenario.simulation.duration if duration is None else duration)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise LabError(f"duration: expected a time > 0 in s, got {duration!r}")
        self.task_names = [tk.name for tk in scenario.tasks]
        # per-frame records
        self.rec: Dict[str, List[Any]] = {k: [] for k in (
            "t", "index", "q", "qdot", "pose", "status", "age", "wheels", "stopping", "send_time",
            "activation", "gain", "error", "solve", "saturated", *STAGES)}
        self.events: List[Tuple[float, str, str]] = []
        self.status, self.reason = "completed", ""
        self.error: Optional[BaseException] = None
        self.opened: List[RobotLink] = []
        self.start_unix_ns = 0
        # what is known of every robot: its last accepted pose and the frame it came in
        self.last_pose = np.full((N, 3), np.nan)
        self.last_index = np.full(N, -1, dtype=np.int64)
        self.wheels = np.zeros((N, 2))
        self.stopping = np.zeros(N, dtype=bool)
        self.team_stop = False
        self.period_est: Optional[float] = None

    def event(self, t: float, robot: str, msg: str, level: int = logging.WARNING) -> None:
        self.events.append((float(t), robot, msg))
        log.log(level, "t=%.3f s %s%s", t, f"{robot}: " if robot else "", msg)

    def _last_t(self) -> float:
        return self.rec["t"][-1] if self.rec["t"] else 0.0

    # ---- the steps

    def open_links(self) -> None:
        if not self.dry_run:
            for link in self.ordered:
                link.open()
                self.opened.append(link)

    def read(self) -> PoseFrame:
        """The next frame; its accepted poses update what is known of the robots."""
        frame = self.source.read()
        ok = frame.status == OK
        self.last_pose[ok] = frame.poses[ok]
        self.last_index[ok] = frame.index
        return frame

    def acquire(self) -> Tuple[PoseFrame, float]:
        """Wait until every robot is seen once: (that frame, its time: the origin of the run's time)."""
        for _attempt in range(self.safety.acquire_frames):
            frame = self.read()
            if np.all(self.last_index >= 0):
                self.start_unix_ns = time.time_ns()
                return frame, frame.t
        never = [n for n, i in zip(self.names, self.last_index) if i < 0]
        raise LabError(f"robots {never} not seen in the first {self.safety.acquire_frames} frames; "
                       "check their marker ids and the calibration")

    def run(self, frame: PoseFrame, t0: float) -> None:
        """The loop, from the acquisition frame until the duration has passed (or the team has stopped)."""
        last_log = -math.inf
        prev_t: Optional[float] = None
        first = True
        while True:
            if not first:
                frame = self.read()
            first = False
            t = frame.t - t0
            if t > self.duration + 1e-9:
                break
            dt = (t - prev_t) if prev_t is not None else None
            if dt is not None and dt > 0:
                self.period_est = dt if self.period_est is None else min(self.period_est, dt)
            prev_t = t
            age = frame.index - self.last_index
            # ---- control: held (flagged) positions of robots not measured in this frame
            c0 = time.perf_counter()
            q, qdot = self.command(t)
            self.apply_safety(t, frame, age)
            saturated = self.wheel_speeds(qdot)
            control = time.perf_counter() - c0
            # ---- send
            s0 = time.perf_counter()
            send_times, sent = self.send(t)
            send = time.perf_counter() - s0
            self.record(t, frame, age, q, qdot, sent, send_times, saturated, control, send)
            if t - last_log >= self.log_every:
                last_log = t
                log.info("t=%.2f s frame %d: grab %.1f ms, localize %.1f ms, control %.2f ms, send %.2f ms",
                         t, frame.index, frame.grab * 1e3, frame.localize * 1e3, control * 1e3, send * 1e3)
            if self.team_stop and not np.any(self.wheels):
                break

    def command(self, t: float) -> Tuple[np.ndarray, np.ndarray]:
        """The controlled points of the last known poses and the controller's velocities for them."""
        q = np.array([_core.controlled_point(self.params[i], self.last_pose[i]) for i in range(self.N)])
        qdot = np.asarray(self.ctrl.step(t, q), dtype=float)
        return q, qdot

    def apply_safety(self, t: float, frame: PoseFrame, age: np.ndarray) -> None:
        """Stop a robot whose pose is stale (resume it when its pose is back), stop the team when one is lost."""
        safety, names = self.safety, self.names
        for i in range(self.N):
            if age[i] > safety.stale_frames:
                if not self.stopping[i]:
                    self.event(t, names[i], f"pose {int(age[i])} frames old ({STATUS[int(frame.status[i])]}): stopping")
                self.stopping[i] = True
            elif self.stopping[i] and not self.team_stop:
                self.stopping[i] = False
                self.event(t, names[i], "pose back: resuming", logging.INFO)
            if age[i] > safety.lost_frames and safety.on_lost == "stop_team" and not self.team_stop:
                self.team_stop = True
                self.status, self.reason = "team_stop", f"{names[i]} lost for {int(age[i])} frames: team stopped"
                self.event(t, names[i], self.reason)

    def wheel_speeds(self, qdot: np.ndarray) -> int:
        """The wheel speeds of this frame (ramped down for a stopping robot); how many are saturated."""
        decel_step = self.safety.decel * (self.period_est if self.period_est is not None else 1.0 / 30.0)
        saturated = 0
        for i in range(self.N):
            if self.stopping[i] or self.team_stop:
                self.wheels[i] = _ramp_down(self.wheels[i], decel_step)
            else:
                p = self.params[i]
                self.wheels[i] = np.asarray(_core.wheel_speeds(p, float(self.last_pose[i, 2]), qdot[i]), float)
                # the core scales a saturated command so that its faster wheel runs at the limit
                saturated += int(np.max(np.abs(self.wheels[i])) >= p.max_wheel_speed * (1 - 1e-12))
        return saturated

    def send(self, t: float) -> Tuple[np.ndarray, np.ndarray]:
        """Send the wheel speeds to every link: (send time per robot, the speeds as sent [m/s])."""
        wheels = self.wheels
        send_times = np.full(self.N, np.nan)
        sent = np.round(wheels * 1000.0) / 1000.0
        if not self.dry_run:
            for i, link in enumerate(self.ordered):
                try:
                    link.send(float(wheels[i, 0]), float(wheels[i, 1]))
                except RobotLinkError as exc:
                    self.status, self.reason = "link_failure", str(exc)
                    self.event(t, self.names[i], f"link failed: {exc}")
                    raise
                send_times[i] = getattr(link, "last_send_time", np.nan)
                last = getattr(link, "last_sent", None)
                if last is not None:
                    sent[i] = np.asarray(last, float) / 1000.0
        else:
            for i, link in enumerate(self.ordered):
                link.send(float(wheels[i, 0]), float(wheels[i, 1]))
        return send_times, sent

    def record(self, t: float, frame: PoseFrame, age: np.ndarray, q: np.ndarray, qdot: np.ndarray,
               sent: np.ndarray, send_times: np.ndarray, saturated: int, control: float, send: float) -> None:
        """Append the frame to the records, the recorder and ``on_frame``."""
        rec, ctrl, task_names = self.rec, self.ctrl, self.task_names
        measured = np.where((frame.status == OK)[:, None], frame.poses, np.nan)
        rec["t"].append(t)
        rec["index"].append(frame.index)
        rec["q"].append(q)
        rec["qdot"].append(qdot)
        rec["pose"].append(measured)
        rec["status"].append(np.asarray(frame.status, np.int8).copy())
        rec["age"].append(age.copy())
        rec["wheels"].append(sent)
        rec["stopping"].append(self.stopping | self.team_stop)
        rec["send_time"].append(send_times)
        st = {s.name: s for s in ctrl.status()}
        rec["activation"].append([st[n].activation if n in st else 0.0 for n in task_names])
        rec["gain"].append([st[n].alpha if n in st else np.nan for n in task_names])
        rec["error"].append([np.asarray(ctrl.error(n), float).copy() if ctrl.has_task(n) else None
                             for n in task_names])
        rec["solve"].append(ctrl.diagnostics.solve_count)
        rec["saturated"].append(saturated)
        for name, value in zip(STAGES, (frame.grab, frame.localize, control, send)):
            rec[name].append(value)
        if self.recorder is not None:
            self.recorder.write_frame(t, self.names, measured, qdot, task_names, rec["error"][-1],
                                      rec["activation"][-1])
        if self.on_frame is not None:
            self.on_frame(len(rec["t"]) - 1, t)

    # ---- the end of the run

    def end(self, status: str, reason: str, error: Optional[BaseException] = None) -> None:
        """The run ended by an interruption or the end of the source (stops follow)."""
        self.status, self.reason = status, reason
        if error is not None:
            self.error = error
        self.event(self._last_t(), "", reason)

    def fail(self, exc: BaseException) -> None:
        """The run ended by an exception (stops follow; it propagates unless a link failed)."""
        if self.status != "link_failure":
            self.status, self.reason = "error", f"{type(exc).__name__}: {exc}"
        self.error = exc

    def stop_and_close(self) -> Dict[str, bool]:
        """Send stop to every robot, close the recorder and the source; whether each robot got its stop."""
        with _sigint_held() as held:  # a second Ctrl-C must not cut the stops short
            stopped = _stop_all(self.names, self.ordered, self.opened, self.dry_run, self.events)
            for closer in ([self.recorder.close] if self.recorder is not None else []) + [self.source.close]:
                try:
                    closer()
                except Exception as exc:  # noqa: BLE001
                    self.events.append((0.0, "", f"closing: {exc}"))
        if held.pending:
            self.events.append((math.nan, "", "Ctrl-C while stopping the robots: held until every stop was sent"))
        return stopped

    def outcome(self, stopped: Dict[str, bool]) -> LiveRun:
        result = (_result(self.scenario, self.names, self.task_names, self.rec, self.events, self.status,
                          self.reason, self.dry_run, self.safety, self.start_unix_ns)
                  if self.rec["t"] else None)
        return LiveRun(result=result, status=self.status, reason=self.reason or "ran to the end", events=self.events,
                       stopped=stopped, error=self.error)


class _sigint_held:
    """Hold Ctrl-C (SIGINT) while the robots are being stopped (``pending`` tells if one came)."""

    def __enter__(self):
        import signal
        import threading

        self.pending = False
        self.old = None
        if threading.current_thread() is threading.main_thread():
            def hold(signum, frame):
                self.pending = True

            self.old = signal.signal(signal.SIGINT, hold)
        return self

    def __exit__(self, *exc):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False


def _stop_all(names: Sequence[str], links: Sequence[RobotLink], opened: Sequence[RobotLink], dry_run: bool,
              events: List[Tuple[float, str, str]]) -> Dict[str, bool]:
    """Send stop to every opened link (a failing one does not keep the others from it), close all."""
    stopped: Dict[str, bool] = {}
    for name, link in zip(names, links):
        if dry_run:
            stopped[name] = False
            continue
        if link not in opened:
            stopped[name] = False
            continue
        try:
            failed = getattr(link, "failed", None)  # a link that knows it failed (the OI driver's)
            if failed:
                raise RobotLinkError(failed)
            link.stop()
            stopped[name] = True
        except Exception as exc:  # noqa: BLE001
            stopped[name] = False
            events.append((math.nan, name, f"stop could not be sent: {exc}"))
            log.error("%s: stop could not be sent: %s", name, exc)
        finally:
            try:
                link.close()
            except Exception:  # noqa: BLE001
                pass
    return stopped


def _result(scenario, names, task_names, rec, events, status, reason, dry_run, safety, start_unix_ns):
    from ..results import SimulationResult
    from ..sim.simulate import _geometry, _obstacle_track, pair_safety

    t = np.asarray(rec["t"], float)
    K, _N = len(t), len(names)
    specs = {tk.name: tk for tk in scenario.tasks}
    errors: Dict[str, np.ndarray] = {}
    for j, n in enumerate(task_names):
        dim = next((len(e[j]) for e in rec["error"] if e[j] is not None), 1)
        errors[n] = np.array([e[j] if e[j] is not None else np.full(dim, np.nan) for e in rec["error"]]).reshape(K, dim)
    obstacles = scenario.obstacles
    obstacle_position = (np.stack([_obstacle_track(o, t) for o in obstacles], axis=1) if obstacles
                         else np.zeros((K, 0, 2)))
    tbg = [specs[n].gain.type == "tbg" for n in task_names]
    stages = {s: np.asarray(rec[s], float) for s in STAGES}
    total = np.sum(list(stages.values()), axis=0) if stages else np.zeros(0)
    index = np.asarray(rec["index"], np.int64)
    dropped = int(np.sum(np.maximum(np.diff(index) - 1, 0))) if K > 1 else 0
    status_arr = np.asarray(rec["status"], np.int8)
    extra = {
        "frame_index": index,
        "wheel_speeds": np.asarray(rec["wheels"], float),          # (K, N, 2) right, left [m/s] as sent
        "pose_status": status_arr,                                  # (K, N) 0 ok, 1 missing, 2 outlier
        "pose_age": np.asarray(rec["age"], np.int64),               # (K, N) frames since the last good pose
        "stopping": np.asarray(rec["stopping"], bool),              # (K, N) safety stop in progress
        "send_time": np.asarray(rec["send_time"], float),          # (K, N) [s]
        **{f"latency_{s}": v for s, v in stages.items()},          # (K,) [s]
        "latency_total": total,
    }
    periods = np.diff(t)
    lab = {
        "status": status,
        "reason": reason or "ran to the end",
        "dry_run": bool(dry_run),
        "start_unix_ns": int(start_unix_ns),
        "frames": K,
        "dropped_frames": dropped,
        "frame_rate_hz": float(1.0 / np.median(periods)) if K > 1 else None,
        "latency": {s: _percentiles(v) for s, v in list(stages.items()) + [("total", total)]},
        "pose_status_counts": {n: {STATUS[c]: int(np.sum(status_arr[:, i] == c)) for c in (OK, MISSING, OUTLIER)}
                               for i, n in enumerate(names)},
        "safety": {"stale_frames": safety.stale_frames, "lost_frames": safety.lost_frames,
                   "on_lost": safety.on_lost, "decel": safety.decel},
        "events": [{"t": (None if not math.isfinite(e[0]) else e[0]), "robot": e[1], "message": e[2]} for e in events],
    }
    return SimulationResult(
        t=t, q=np.asarray(rec["q"], float), qdot=np.asarray(rec["qdot"], float),
        pose=np.asarray(rec["pose"], float), robot_names=list(names),
        task_names=list(task_names), task_levels=[specs[n].level for n in task_names],
        task_kinds=[specs[n].kind for n in task_names], task_robots=[list(specs[n].robots) for n in task_names],
        task_error=errors, activation=np.asarray(rec["activation"], float).reshape(K, len(task_names)),
        gain=np.asarray(rec["gain"], float).reshape(K, len(task_names)),
        tbg_t0=[specs[n].gain.t0 if b else None for n, b in zip(task_names, tbg)],
        tbg_tf=[specs[n].gain.tf if b else None for n, b in zip(task_names, tbg)],
        delta=[specs[n].gain.delta if b else None for n, b in zip(task_names, tbg)],
        tbg_alpha0=[specs[n].gain.alpha0 if b else None for n, b in zip(task_names, tbg)],
        obstacle_names=[o.name for o in obstacles], obstacle_position=obstacle_position,
        obstacle_safety=np.array([o.safety_distance for o in obstacles], dtype=float),
        step_wall_time=stages["control"], solve_count=np.asarray(rec["solve"], np.int64),
        radius=np.array([r.radius for r in scenario.robots], dtype=float),
        saturated=np.asarray(rec["saturated"], np.int64),
        scenario=scenario.to_dict(), geometry=_geometry(scenario),
        pair_safety=pair_safety([specs[n] for n in task_names]),
        extra=extra, extra_summary={"lab": lab},
    )
