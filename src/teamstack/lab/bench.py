"""A hardware-in-the-loop test bench without hardware.

* :class:`PinholeCamera` and :class:`MarkerRenderer` draw the markers of
  simulated robots and the reference markers into camera frames, seen in
  perspective, with blur, sensor noise, uneven and changing lighting and
  occlusion.
* :class:`FakeCreate` is an iRobot Create on a pseudo-terminal
  (``os.openpty``): the driver opens its slave side with pyserial like a real
  port, the fake decodes the Open Interface bytes arriving on the master
  side and moves a simulated differential-drive robot with the wheel speeds
  it received (exact arcs, mm/s resolution, as a Create does).
* :class:`BenchWorld` ties them together as a camera (a
  :class:`~teamstack.lab.live.FrameSource`): each frame advances the fake
  robots to the frame's time and renders them. With ``realtime=False`` frames
  come as fast as the loop takes them, on a simulated clock at the camera's
  rate; with ``realtime=True`` the world waits for the wall clock like a real
  camera and drops the frames the loop was too slow to take.
"""

from __future__ import annotations

import math
import os
import time
import tty
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from .localize import ReferenceMarker, RobotMarker, _cv2, dictionary, marker_corners
from .oi import OPCODES

__all__ = ["PinholeCamera", "MarkerRenderer", "Effects", "FakeCreate", "BenchWorld", "default_references"]


# ----------------------------------------------------------------------------
# rendering
# ----------------------------------------------------------------------------


class PinholeCamera:
    """A pinhole camera above the floor.

    It stands at ``position`` (x, y, z) [m], looks at ``target`` on the floor
    and has a horizontal field of view ``fov_deg`` over ``width`` pixels.
    The image's up direction is the floor's +y as far as the tilt allows
    (so the printed markers are seen unmirrored).
    """

    def __init__(self, width: int = 1280, height: int = 720, *, position: Sequence[float] = (0.0, -0.4, 3.6),
                 target: Sequence[float] = (0.0, 0.0, 0.0), fov_deg: float = 72.0) -> None:
        self.width, self.height = int(width), int(height)
        f = 0.5 * self.width / math.tan(math.radians(fov_deg) / 2)
        self.K = np.array([[f, 0, 0.5 * self.width - 0.5], [0, f, 0.5 * self.height - 0.5], [0, 0, 1.0]])
        c = np.asarray(position, float)
        z = np.asarray(target, float) - c
        z /= np.linalg.norm(z)                 # optical axis
        x = np.cross(z, [0.0, 1.0, 0.0])       # image right ~ floor +x
        if np.linalg.norm(x) < 1e-9:
            x = np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        if x[0] < 0:
            x = -x
        y = np.cross(z, x)                     # image down
        R = np.vstack([x, y, z])               # world -> camera
        self.P = self.K @ np.hstack([R, -(R @ c)[:, None]])

    def plane_homography(self, height: float = 0.0) -> np.ndarray:
        """Homography (3, 3) from floor (x, y) [m] on the plane z = ``height`` to image pixels."""
        P = self.P
        return np.column_stack([P[:, 0], P[:, 1], P[:, 2] * height + P[:, 3]])

    def project(self, pts: np.ndarray, height: float = 0.0) -> np.ndarray:
        H = self.plane_homography(height)
        p = np.column_stack([np.asarray(pts, float).reshape(-1, 2), np.ones(len(np.asarray(pts).reshape(-1, 2)))])
        h = p @ H.T
        return h[:, :2] / h[:, 2:3]


def default_references(extent: Tuple[float, float] = (1.9, 1.2), size: float = 0.2,
                       ids: Sequence[int] = (40, 41, 42, 43)) -> List[ReferenceMarker]:
    """Four reference markers at the corners of a rectangle ±extent around the origin."""
    ex, ey = extent
    pos = [(-ex, -ey), (ex, -ey), (ex, ey), (-ex, ey)]
    return [ReferenceMarker(int(i), p, size) for i, p in zip(ids, pos)]


@dataclass
class Effects:
    """Image degradations of one frame (all optional)."""

    blur_sigma: float = 0.0       # Gaussian blur [px]
    noise_sigma: float = 0.0      # sensor noise [grey levels]
    gain: float = 1.0             # global brightness factor
    gradient: float = 0.0         # brightness change from left to right edge (fraction)
    hidden: Sequence[int] = ()    # marker ids not drawn (fully occluded)
    occluders: Sequence[Tuple[float, float, float]] = ()  # dark discs on the marker plane: (x, y, radius) [m]


EffectsArg = Union[Effects, Callable[[int, float], Effects], None]
"""The image degradations of a bench: one :class:`Effects` for every frame, or ``effects(k, t)`` per frame."""


class MarkerRenderer:
    """Draws markers lying on the marker plane (z = ``plane_height``) into camera frames."""

    def __init__(self, camera: PinholeCamera, dictionary_name: str = "DICT_4X4_50", *, plane_height: float = 0.0,
                 floor_level: int = 120, seed: int = 0) -> None:
        self.cv2 = _cv2()
        self.camera = camera
        self.dictionary = dictionary(dictionary_name)
        self.H = camera.plane_homography(plane_height)
        self.floor_level = int(floor_level)
        self.rng = np.random.default_rng(seed)
        self._sources: Dict[Tuple[int, int], np.ndarray] = {}
        w, h = camera.width, camera.height
        # a slightly textured floor, fixed for the whole run
        tex = self.rng.normal(0.0, 6.0, size=(h // 8 + 1, w // 8 + 1)).astype(np.float32)
        tex = self.cv2.resize(tex, (w, h), interpolation=self.cv2.INTER_LINEAR)
        self._floor = np.clip(self.floor_level + tex, 0, 255).astype(np.float32)
        self._ramp = np.ascontiguousarray(np.broadcast_to(np.linspace(-0.5, 0.5, w, dtype=np.float32)[None, :], (h, w)))
        self._noise = [self.rng.standard_normal(size=(h, w)).astype(np.float32) for _ in range(4)]

    def _source(self, marker_id: int, px: int) -> np.ndarray:
        """The marker image with a white quiet zone of one cell, ``px`` pixels per cell."""
        key = (marker_id, px)
        if key not in self._sources:
            cells = self.dictionary.markerSize + 2  # bits plus the black border
            img = self.cv2.aruco.generateImageMarker(self.dictionary, int(marker_id), cells * px, borderBits=1)
            self._sources[key] = self.cv2.copyMakeBorder(img, px, px, px, px, self.cv2.BORDER_CONSTANT, value=255)
        return self._sources[key]

    def _draw_marker(self, frame: np.ndarray, marker_id: int, center: Sequence[float], theta: float,
                     size: float) -> None:
        cv2 = self.cv2
        cells = self.dictionary.markerSize + 2
        corners_floor = marker_corners(center, theta, size)
        img_c = _h(self.H, corners_floor)
        side_px = float(np.mean(np.linalg.norm(np.diff(np.vstack([img_c, img_c[:1]]), axis=0), axis=1)))
        px = int(min(64, max(4, math.ceil(2.0 * side_px / cells))))   # about 2x oversampled
        src = self._source(marker_id, px)
        n = src.shape[0]
        # source pixel corners of the black square (inside the one-cell quiet zone)
        a, b = px - 0.5, px + cells * px - 0.5
        src_c = np.array([[a, a], [b, a], [b, b], [a, b]], dtype=np.float64)
        M = cv2.getPerspectiveTransform(src_c.astype(np.float32), img_c.astype(np.float32))
        quad = _h(M, np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]]))
        x0, y0 = np.floor(quad.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + 2
        H, W = frame.shape
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
        if x1 <= x0 or y1 <= y0:
            return
        T = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1.0]]) @ M
        patch = np.ascontiguousarray(frame[y0:y1, x0:x1])
        cv2.warpPerspective(src.astype(np.float32), T, (x1 - x0, y1 - y0), dst=patch, flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_TRANSPARENT)
        frame[y0:y1, x0:x1] = patch

    def render(self, markers: Iterable[Tuple[int, Tuple[float, float], float, float]],
               effects: Optional[Effects] = None, bodies: Iterable[Tuple[float, float, float]] = ()) -> np.ndarray:
        """A grayscale uint8 frame.

        ``markers``: (id, centre, theta, size) on the marker plane;
        ``bodies``: dark discs (x, y, radius) drawn under the markers (robot bodies).
        """
        cv2 = self.cv2
        e = effects or Effects()
        frame = self._floor.copy()
        for (x, y, r) in bodies:
            ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
            poly = _h(self.H, np.column_stack([x + r * np.cos(ang), y + r * np.sin(ang)]))
            cv2.fillPoly(frame, [np.round(poly * 16).astype(np.int32)], 45.0, lineType=cv2.LINE_AA, shift=4)
        hidden = set(int(i) for i in e.hidden)
        for mid, c, th, s in markers:
            if int(mid) not in hidden:
                self._draw_marker(frame, int(mid), c, th, s)
        for (x, y, r) in e.occluders:
            ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
            poly = _h(self.H, np.column_stack([x + r * np.cos(ang), y + r * np.sin(ang)]))
            cv2.fillPoly(frame, [np.round(poly * 16).astype(np.int32)], 30.0, lineType=cv2.LINE_AA, shift=4)
        if e.blur_sigma > 0:
            frame = cv2.GaussianBlur(frame, (0, 0), e.blur_sigma)
        if e.gradient != 0.0:
            frame = cv2.multiply(frame, cv2.addWeighted(self._ramp, e.gradient, self._ramp, 0.0, 1.0))
        if e.noise_sigma > 0:
            # one of a few stored noise fields, shifted by a random offset each frame
            base = self._noise[int(self.rng.integers(len(self._noise)))]
            dy, dx = (int(v) for v in self.rng.integers(0, 64, size=2))
            noise = np.roll(base, (dy, dx), axis=(0, 1)) if (dx or dy) else base
            frame = cv2.scaleAdd(noise, float(e.noise_sigma), frame)
        if e.gain != 1.0:
            frame = cv2.multiply(frame, float(e.gain))
        out = np.empty(frame.shape, np.uint8)
        return cv2.convertScaleAbs(frame, out)  # saturating cast to 0..255


def _h(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.asarray(pts, float).reshape(-1, 2)
    h = np.column_stack([p, np.ones(len(p))]) @ np.asarray(H, float).T
    return h[:, :2] / h[:, 2:3]


# ----------------------------------------------------------------------------
# the fake Create
# ----------------------------------------------------------------------------

_DATA_BYTES = {128: 0, 131: 0, 132: 0, 145: 4, 173: 0}
_MODE_AFTER = {128: "passive", 131: "safe", 132: "full", 173: "off"}


@dataclass
class Command:
    """One decoded OI command: time it was read [s], name, data (Drive Direct: right, left mm/s)."""

    t: float
    name: str
    data: Tuple[int, ...] = ()


class FakeCreate:
    """An iRobot Create on a pseudo-terminal.

    ``port`` is the slave device path to give the driver. :meth:`poll`
    reads and decodes what arrived; :meth:`advance` moves the robot to a
    later time with the wheel speeds it last accepted (Drive Direct is
    obeyed only in Safe or Full mode, as on the robot). ``commands`` lists
    every decoded command; unknown opcodes are recorded as ``unknown``.
    """

    def __init__(self, pose: Sequence[float], *, axle_length: float, name: str = "", t0: float = 0.0) -> None:
        self.name = name
        self.axle_length = float(axle_length)
        self.pose = np.array(pose, dtype=float)
        self.t = float(t0)
        self.mode = "off"
        self.wheels = (0, 0)  # (right, left) mm/s being obeyed
        self.commands: List[Command] = []
        self.bytes_received = 0
        self._buf = bytearray()
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self._slave)
        self.stalled = False
        self.unplugged = False
        self._stall_fd: Optional[int] = None

    # ------------------------------------------------------------ decoding
    def poll(self, t: Optional[float] = None) -> int:
        """Read and decode everything that arrived; returns the number of bytes read."""
        if self.stalled and not self.unplugged:
            self._fill()
        if self.stalled or self.unplugged:
            return 0
        t = self.t if t is None else float(t)
        n = 0
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            n += len(chunk)
            self._buf.extend(chunk)
        self.bytes_received += n
        self._decode(t)
        return n

    def _decode(self, t: float) -> None:
        buf = self._buf
        while buf:
            op = buf[0]
            if op not in _DATA_BYTES:
                self.commands.append(Command(t, "unknown", (op,)))
                del buf[0]
                continue
            need = 1 + _DATA_BYTES[op]
            if len(buf) < need:
                return
            data = bytes(buf[1:need])
            del buf[:need]
            if op == OPCODES["drive_direct"]:
                r = int.from_bytes(data[0:2], "big", signed=True)
                l = int.from_bytes(data[2:4], "big", signed=True)
                self.commands.append(Command(t, "drive_direct", (r, l)))
                if self.mode in ("safe", "full"):
                    self.wheels = (max(-500, min(500, r)), max(-500, min(500, l)))
            else:
                name = {128: "start", 131: "safe", 132: "full", 173: "stop"}[op]
                self.commands.append(Command(t, name))
                if op == 131 or op == 132:
                    if self.mode != "off":
                        self.mode = _MODE_AFTER[op]
                else:
                    self.mode = _MODE_AFTER[op]
                if self.mode in ("passive", "off"):
                    self.wheels = (0, 0)

    # ------------------------------------------------------------ motion
    def advance(self, t: float) -> None:
        """Move the robot to time ``t`` [s] along the exact arc of its wheel speeds."""
        dt = float(t) - self.t
        if dt <= 0:
            return
        vr, vl = self.wheels[0] / 1000.0, self.wheels[1] / 1000.0
        v, w = 0.5 * (vr + vl), (vr - vl) / self.axle_length
        x, y, th = self.pose
        if abs(w) < 1e-12:
            x += v * dt * math.cos(th)
            y += v * dt * math.sin(th)
        else:
            x += v / w * (math.sin(th + w * dt) - math.sin(th))
            y -= v / w * (math.cos(th + w * dt) - math.cos(th))
            th += w * dt
        self.pose = np.array([x, y, math.remainder(th, 2 * math.pi)])
        self.t = float(t)

    # ------------------------------------------------------------ queries
    def drive_commands(self) -> List[Command]:
        return [c for c in self.commands if c.name == "drive_direct"]

    @property
    def received_stop(self) -> bool:
        """The last drive command received was zero on both wheels and the wheels stand still."""
        drives = self.drive_commands()
        return bool(drives) and drives[-1].data == (0, 0) and self.wheels == (0, 0)

    # ------------------------------------------------------------ faults
    def stall(self) -> None:
        """The port stops accepting writes: its queue is kept full and never read again
        (refilled at every :meth:`poll`, since the kernel may move some bytes on)."""
        self.poll()
        self.stalled = True
        if self._stall_fd is None:
            self._stall_fd = os.open(self.port, os.O_WRONLY | os.O_NOCTTY | os.O_NONBLOCK)
        self._fill()

    def _fill(self) -> None:
        for chunk in (4096, 64, 1):
            try:
                while True:
                    assert self._stall_fd is not None  # opened by the caller
                    os.write(self._stall_fd, b"\x00" * chunk)
            except BlockingIOError:
                pass

    def unplug(self) -> None:
        """The cable is pulled: the master side closes and writes fail with an I/O error."""
        self.poll()
        self.unplugged = True
        with _quiet():
            os.close(self.master)

    def close(self) -> None:
        for fd in (self._stall_fd, self._slave, None if self.unplugged else self.master):
            if fd is not None:
                with _quiet():
                    os.close(fd)
        self._stall_fd = None
        self.unplugged = True

    def __enter__(self) -> "FakeCreate":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _quiet:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return isinstance(exc[1], OSError)


# ----------------------------------------------------------------------------
# the world: fake robots seen by a rendered camera
# ----------------------------------------------------------------------------


class BenchWorld:
    """Fake Creates seen by a rendered camera: a :class:`~teamstack.lab.live.FrameSource`.

    Parameters
    ----------
    robots : mapping name -> (FakeCreate, RobotMarker)
    camera, renderer : the rendering (a default 1280x720 camera if omitted)
    references : reference markers drawn in every frame
    fps : camera rate [Hz]
    realtime : wait for the wall clock between frames (and drop the frames the
        caller was too slow to take) instead of running on a simulated clock
    effects : ``effects(k, t) -> Effects`` per frame (blur, noise, occlusion ...), or one
        :class:`Effects` for every frame
    latency : delay [s] between a frame and the moment the commands sent in
        reply to it take effect on the robots (simulated clock only)
    """

    def __init__(self, robots: Mapping[str, Tuple[FakeCreate, RobotMarker]], *, references: Sequence[ReferenceMarker],
                 camera: Optional[PinholeCamera] = None, renderer: Optional[MarkerRenderer] = None,
                 fps: float = 30.0, realtime: bool = False,
                 effects: EffectsArg = None, latency: float = 0.0,
                 body_radius: float = 0.17, dictionary_name: str = "DICT_4X4_50") -> None:
        self.robots = dict(robots)
        self.references = list(references)
        self.camera = camera or PinholeCamera()
        self.renderer = renderer or MarkerRenderer(self.camera, dictionary_name)
        self.fps = float(fps)
        self.period = 1.0 / self.fps
        self.realtime = bool(realtime)
        self.effects = effects
        self.latency = float(latency)
        self.body_radius = float(body_radius)
        self.k = -1
        self.t = 0.0
        self.dropped = 0
        self._wall0: Optional[float] = None
        self.true_poses: List[np.ndarray] = []  # ground truth at each frame given out

    def marker_pose(self, name: str) -> Tuple[Tuple[float, float], float]:
        """Centre and heading of a robot's marker (its offset applied to the robot's pose)."""
        fake, m = self.robots[name]
        x, y, th = fake.pose
        c, s = math.cos(th), math.sin(th)
        ox, oy = m.offset
        return (x + c * ox - s * oy, y + s * ox + c * oy), th

    def render(self, effects: Optional[Effects] = None) -> np.ndarray:
        markers = [(r.id, r.position, r.theta, r.size) for r in self.references]
        bodies = []
        for name, (fake, m) in self.robots.items():
            c, th = self.marker_pose(name)
            markers.append((m.id, c, th, m.size))
            bodies.append((fake.pose[0], fake.pose[1], self.body_radius))
        return self.renderer.render(markers, effects, bodies)

    def _step_robots(self, t: float) -> None:
        for fake, _ in self.robots.values():
            if self.latency > 0 and t - self.t > self.latency:
                fake.advance(self.t + self.latency)
            fake.poll(min(t, self.t + self.latency))
            fake.advance(t)

    def grab(self) -> Tuple[np.ndarray, float, int]:
        """The next frame: (image, time [s], frame index)."""
        if self.realtime:
            now = time.perf_counter()
            if self._wall0 is None:
                self._wall0 = now
            k = max(self.k + 1, int(math.floor((now - self._wall0) * self.fps)))
            wake = self._wall0 + k * self.period
            if wake > now:
                time.sleep(wake - now)
            self.dropped += k - (self.k + 1)
        else:
            k = self.k + 1
        t = k * self.period
        if k > 0:
            self._step_robots(t)
        self.k, self.t = k, t
        eff = self.effects(k, t) if callable(self.effects) else self.effects
        self.true_poses.append(np.array([f.pose for f, _ in self.robots.values()]))
        return self.render(eff), t, k

    def close(self) -> None:
        """Read what the robots were sent last (e.g. the final stops)."""
        for fake, _ in self.robots.values():
            fake.poll(self.t)


# ----------------------------------------------------------------------------
# a whole bench for a scenario
# ----------------------------------------------------------------------------


@dataclass
class Bench:
    """Everything :func:`build_bench` made: pass ``source`` and ``links`` to
    :func:`~teamstack.lab.live.run_live`; ``fakes`` are the simulated robots."""

    world: "BenchWorld"
    source: Any
    links: Dict[str, Any]
    fakes: Dict[str, FakeCreate]
    calibration: Any
    localizer: Any

    def close(self) -> None:
        self.world.close()
        for f in self.fakes.values():
            f.close()

    def __enter__(self) -> "Bench":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def build_bench(scenario: Any, *, width: int = 1280, height: int = 720, fps: float = 30.0, realtime: bool = False,
                effects: EffectsArg = None, marker_size: float = 0.2,
                model: str = "create1", latency: float = 0.0,
                camera: Optional[PinholeCamera] = None, seed: int = 0) -> Bench:
    """A test bench for a scenario: one fake Create per robot at its initial pose
    (marker ids 0, 1, … in the scenario's order), a rendered camera calibrated on
    the default reference markers, and a :class:`~teamstack.lab.oi.CreateLink`
    per robot on its fake's pseudo-terminal."""
    from ..scenario import Scenario, load_scenario
    from ..sim import robot_params
    from .live import CameraPoseSource
    from .localize import Localizer, calibrate
    from .oi import CreateLink

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if camera is None:
        camera = PinholeCamera(width, height, fov_deg=72.0 if width / height > 1.5 else 80.0)
    renderer = MarkerRenderer(camera, seed=seed)
    refs = default_references(size=marker_size)
    fakes: Dict[str, FakeCreate] = {}
    robots: Dict[str, Tuple[FakeCreate, RobotMarker]] = {}
    markers: Dict[str, RobotMarker] = {}
    try:
        for i, spec in enumerate(scenario.robots):
            # the fake robot has the geometry of the scenario's robot model (the simulator's)
            fake = FakeCreate(spec.pose, axle_length=robot_params(spec).axle_length, name=spec.name)
            fakes[spec.name] = fake
            markers[spec.name] = RobotMarker(i, marker_size)
            robots[spec.name] = (fake, markers[spec.name])
        radii = [robot_params(s).footprint_radius for s in scenario.robots]
        world = BenchWorld(robots, references=refs, camera=camera, renderer=renderer, fps=fps, realtime=realtime,
                           effects=effects, latency=latency, body_radius=max(radii) if any(radii) else 0.17)
        ref_markers = [(r.id, r.position, r.theta, r.size) for r in refs]
        cal = calibrate([renderer.render(ref_markers, Effects(noise_sigma=2.0)) for _ in range(5)], refs)
        localizer = Localizer(cal, markers)
        links = {n: CreateLink(f.port, model, name=n) for n, f in fakes.items()}
    except BaseException:
        for f in fakes.values():
            f.close()
        raise
    return Bench(world=world, source=CameraPoseSource(world, localizer), links=links, fakes=fakes,
                 calibration=cal, localizer=localizer)
