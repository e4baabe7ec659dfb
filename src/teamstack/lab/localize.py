"""Camera localization of marked robots on the floor plane (OpenCV ArUco / AprilTag).

A top-view camera sees square fiducial markers: *reference markers* fixed at
known positions, and one marker on top of each robot. :func:`calibrate`
finds the homography ``H`` that maps image pixels to floor coordinates [m]
from the corners of the reference markers (one image, or many frames of a
short video, averaged); :class:`Localizer` then turns each frame into one
pose ``(x, y, θ)`` per robot, flagged ``ok``, ``missing`` or ``outlier``.

Conventions (one definition, used by the localizer and the test bench):
a marker lies face up; its printed right-hand side points along the robot's
heading θ and its printed top to the robot's left (:func:`marker_corners`).
Floor coordinates are right-handed, x and y in metres, θ counter-clockwise
from +x. The homography maps the plane the markers lie in: put the
reference markers at the height of the robots' markers (or accept the
parallax error ``h·d/Z`` of a marker at height h seen at distance d from the
image centre by a camera at height Z).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..errors import CalibrationError, TeamstackError

__all__ = [
    "CalibrationError",
    "ReferenceMarker",
    "RobotMarker",
    "Calibration",
    "calibrate",
    "load_calibration",
    "Localizer",
    "Detections",
    "marker_corners",
    "make_detector",
    "DICTIONARIES",
    "STATUS",
    "OK",
    "MISSING",
    "OUTLIER",
]

CALIBRATION_FORMAT = "teamstack-calibration"
CALIBRATION_VERSION = 1

OK, MISSING, OUTLIER = 0, 1, 2
STATUS = {OK: "ok", MISSING: "missing", OUTLIER: "outlier"}
"""Per-robot, per-frame detection status codes."""

DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_5X5_50", "DICT_5X5_100", "DICT_6X6_50",
                "DICT_6X6_250", "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9",
                "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11")
"""Marker dictionaries accepted by name (ArUco and AprilTag families built into OpenCV)."""


def _cv2():
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - the 'lab' extra is missing
        raise TeamstackError(f"the lab tools need OpenCV: pip install 'teamstack[lab]' ({exc})") from None
    if not hasattr(cv2, "aruco") or not hasattr(cv2.aruco, "ArucoDetector"):  # pragma: no cover
        raise TeamstackError(f"OpenCV {cv2.__version__} has no cv2.aruco.ArucoDetector; need opencv >= 4.7")
    return cv2


def dictionary(name: str) -> Any:
    """The OpenCV marker dictionary called ``name`` (see :data:`DICTIONARIES`)."""
    cv2 = _cv2()
    if name not in DICTIONARIES:
        raise CalibrationError(f"dictionary: expected one of {', '.join(DICTIONARIES)}, got {name!r}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def make_detector(dictionary_name: str = "DICT_4X4_50", *, refine: str = "subpix",
                  threshold_window: int = 9) -> Any:
    """An ``ArucoDetector`` for the dictionary, with sub-pixel corner refinement.

    ``refine``: ``'subpix'`` (default), ``'contour'``, ``'apriltag'`` or ``'none'``."""
    cv2 = _cv2()
    params = cv2.aruco.DetectorParameters()
    methods = {"subpix": cv2.aruco.CORNER_REFINE_SUBPIX, "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
               "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG, "none": cv2.aruco.CORNER_REFINE_NONE}
    if refine not in methods:
        raise CalibrationError(f"refine: expected one of {', '.join(methods)}, got {refine!r}")
    params.cornerRefinementMethod = methods[refine]
    # one adaptive-threshold scale (a 9 px window) instead of OpenCV's three (3, 13, 23):
    # markers of 30-150 px on a top-view frame are found as reliably, about 4x faster
    params.adaptiveThreshWinSizeMin = threshold_window
    params.adaptiveThreshWinSizeMax = threshold_window
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 30
    params.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(dictionary(dictionary_name), params)


def marker_corners(center: Sequence[float], theta: float, size: float) -> np.ndarray:
    """Floor coordinates (4, 2) of a marker's corners in the detector's order
    (printed top-left, top-right, bottom-right, bottom-left) for a marker
    centred at ``center`` whose printed right points along ``theta``.
    ``size`` is the side of the black square [m]."""
    c = np.asarray(center, dtype=float)
    ex = np.array([math.cos(theta), math.sin(theta)]) * (0.5 * size)
    ey = np.array([-math.sin(theta), math.cos(theta)]) * (0.5 * size)
    return np.array([c - ex + ey, c + ex + ey, c + ex - ey, c - ex - ey])


def _pose_from_corners(floor: np.ndarray) -> Tuple[float, float, float, float]:
    """Centre x, y, heading θ and mean side length of a marker from its floor corners (4, 2)."""
    cx, cy = floor.mean(axis=0)
    right = (floor[1] - floor[0]) + (floor[2] - floor[3])  # top and bottom edges, towards printed right
    up = (floor[0] - floor[3]) + (floor[1] - floor[2])     # left and right edges, towards printed top
    d = right + np.array([up[1], -up[0]])                  # up turned by -90° points right too
    sides = np.linalg.norm(np.diff(np.vstack([floor, floor[:1]]), axis=0), axis=1)
    return float(cx), float(cy), math.atan2(d[1], d[0]), float(sides.mean())


def _apply_h(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.asarray(pts, dtype=float).reshape(-1, 2)
    h = np.column_stack([p, np.ones(len(p))]) @ H.T
    return h[:, :2] / h[:, 2:3]


# ----------------------------------------------------------------------------
# calibration
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ReferenceMarker:
    """A marker fixed at a known floor position: ``id``, centre ``(x, y)`` [m],
    side ``size`` [m] and orientation ``theta`` [rad] of its printed right."""

    id: int
    position: Tuple[float, float]
    size: float
    theta: float = 0.0

    def corners(self) -> np.ndarray:
        return marker_corners(self.position, self.theta, self.size)


@dataclass(frozen=True)
class RobotMarker:
    """The marker on a robot: ``id``, side ``size`` [m] and the marker centre's
    ``offset`` (forward, left) [m] from the robot's axle centre."""

    id: int
    size: float
    offset: Tuple[float, float] = (0.0, 0.0)


@dataclass
class Calibration:
    """Image → floor homography with the facts needed to check and reuse it."""

    homography: np.ndarray              # (3, 3), image px -> floor m
    image_size: Tuple[int, int]         # (width, height) px
    dictionary: str
    references: List[ReferenceMarker]
    rms_px: float                       # RMS reprojection error of the reference corners [px]
    max_px: float
    rms_floor_m: float                  # RMS error of the reference corners mapped to the floor [m]
    frames: int = 1
    per_marker_px: Dict[int, float] = field(default_factory=dict)

    def image_to_floor(self, pts: np.ndarray) -> np.ndarray:
        return _apply_h(self.homography, pts)

    def floor_to_image(self, pts: np.ndarray) -> np.ndarray:
        return _apply_h(np.linalg.inv(self.homography), pts)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "image_size": list(self.image_size),
            "dictionary": self.dictionary,
            "homography_image_to_floor": np.asarray(self.homography).tolist(),
            "reference_markers": [{"id": r.id, "position": list(r.position), "size": r.size, "theta": r.theta}
                                  for r in self.references],
            "rms_reprojection_px": self.rms_px,
            "max_reprojection_px": self.max_px,
            "rms_floor_m": self.rms_floor_m,
            "per_marker_rms_px": {str(k): v for k, v in self.per_marker_px.items()},
            "frames": self.frames,
        }

    def save(self, path: os.PathLike) -> Path:
        """Write the calibration as JSON through teamstack's safe writer (a temporary file
        renamed into place; a file of the user's at ``path`` is refused, never replaced)."""
        from ..results.output import output_file

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with output_file(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(self.to_dict(), fh, indent=2)
                fh.write("\n")
        return path


def parse_reference_markers(value: Any, where: str) -> List[ReferenceMarker]:
    """Reference markers from a list of mappings ``{id, position: [x, y], size, theta?}``."""
    if not isinstance(value, (list, tuple)) or not value:
        raise CalibrationError(f"{where}: expected a non-empty list of reference markers "
                               "{{id, position: [x, y], size[, theta]}}")
    out, seen = [], set()
    for i, m in enumerate(value):
        w = f"{where}[{i}]"
        if not isinstance(m, Mapping):
            raise CalibrationError(f"{w}: expected a mapping with id, position, size")
        try:
            mid = m["id"]
            pos = m["position"]
            size = m["size"]
        except KeyError as exc:
            raise CalibrationError(f"{w}: missing key {exc.args[0]!r} (expected id, position: [x, y], size)") from None
        if isinstance(mid, bool) or not isinstance(mid, int) or mid < 0:
            raise CalibrationError(f"{w}.id: expected a marker id (integer >= 0), got {mid!r}")
        if mid in seen:
            raise CalibrationError(f"{w}.id: marker id {mid} listed twice")
        seen.add(mid)
        try:
            p = tuple(float(v) for v in pos)
            s = float(size)
            th = float(m.get("theta", 0.0))
        except (TypeError, ValueError):
            raise CalibrationError(f"{w}: position must be [x, y] in m, size and theta numbers") from None
        if len(p) != 2 or not all(math.isfinite(v) for v in p):
            raise CalibrationError(f"{w}.position: expected two finite numbers [x, y] in m, got {pos!r}")
        if not (math.isfinite(s) and s > 0):
            raise CalibrationError(f"{w}.size: expected a side length > 0 in m, got {size!r}")
        out.append(ReferenceMarker(int(mid), (p[0], p[1]), s, th))
    return out


def load_reference_file(path: os.PathLike) -> Tuple[List[ReferenceMarker], str]:
    """Read a YAML/JSON file ``{dictionary: ..., reference_markers: [...]}``."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such file")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise CalibrationError(f"{path}: not valid YAML/JSON: {exc}") from None
    if not isinstance(doc, Mapping):
        raise CalibrationError(f"{path}: expected a mapping with 'reference_markers'")
    refs = parse_reference_markers(doc.get("reference_markers"), f"{path}: reference_markers")
    name = doc.get("dictionary", "DICT_4X4_50")
    if name not in DICTIONARIES:
        raise CalibrationError(f"{path}: dictionary: expected one of {', '.join(DICTIONARIES)}, got {name!r}")
    return refs, name


def calibrate(frames: Iterable[np.ndarray], references: Sequence[ReferenceMarker], *,
              dictionary_name: str = "DICT_4X4_50", min_markers: int = 3) -> Calibration:
    """Floor homography from frames showing the reference markers.

    Each reference marker's image corners are averaged over the frames in
    which it is detected (a short video of a static scene averages the
    pixel noise away); the homography is fitted to all corners of all seen
    markers (RANSAC, then least squares on the inliers).

    Raises :class:`CalibrationError` when fewer than ``min_markers`` reference
    markers are seen (naming the ones that are not) or the frames differ in size.
    """
    cv2 = _cv2()
    if len(references) < 1:
        raise CalibrationError("references: expected at least one reference marker")
    detector = make_detector(dictionary_name)
    by_id = {r.id: r for r in references}
    sums: Dict[int, np.ndarray] = {}
    counts: Dict[int, int] = {}
    size: Optional[Tuple[int, int]] = None
    n_frames = 0
    for frame in frames:
        img = _gray(frame)
        sz = (img.shape[1], img.shape[0])
        if size is None:
            size = sz
        elif sz != size:
            raise CalibrationError(f"frame {n_frames}: size {sz[0]}x{sz[1]} differs from the first frame's "
                                   f"{size[0]}x{size[1]}")
        n_frames += 1
        corners, ids, _ = detector.detectMarkers(img)
        if ids is None:
            continue
        flat = ids.ravel().tolist()
        for c, mid in zip(corners, flat):
            if mid in by_id and flat.count(mid) == 1:
                sums[mid] = sums.get(mid, 0) + c.reshape(4, 2).astype(float)
                counts[mid] = counts.get(mid, 0) + 1
    if n_frames == 0 or size is None:
        raise CalibrationError("no frames to calibrate from")
    seen = sorted(sums)
    if len(seen) < max(1, min_markers):
        missing = sorted(set(by_id) - set(seen))
        raise CalibrationError(f"only {len(seen)} of {len(references)} reference markers seen in {n_frames} "
                               f"frame(s) (need {min_markers}); not found: ids {missing}")
    img_pts = np.vstack([sums[m] / counts[m] for m in seen])
    floor_pts = np.vstack([by_id[m].corners() for m in seen])
    method = cv2.RANSAC if len(seen) >= 3 else 0
    H, mask = cv2.findHomography(img_pts.astype(np.float64), floor_pts.astype(np.float64), method, 0.01)
    if H is None or not np.all(np.isfinite(H)):
        raise CalibrationError("the reference markers do not determine a homography (are they collinear?)")
    Hinv = np.linalg.inv(H)
    reproj = _apply_h(Hinv, floor_pts)
    err_px = np.linalg.norm(reproj - img_pts, axis=1)
    err_floor = np.linalg.norm(_apply_h(H, img_pts) - floor_pts, axis=1)
    per_marker = {m: float(np.sqrt(np.mean(err_px[4 * i:4 * i + 4] ** 2))) for i, m in enumerate(seen)}
    return Calibration(
        homography=H / H[2, 2],
        image_size=size,
        dictionary=dictionary_name,
        references=[by_id[m] for m in seen],
        rms_px=float(np.sqrt(np.mean(err_px ** 2))),
        max_px=float(err_px.max()),
        rms_floor_m=float(np.sqrt(np.mean(err_floor ** 2))),
        frames=n_frames,
        per_marker_px=per_marker,
    )


def load_calibration(path: os.PathLike) -> Calibration:
    """Read a calibration file written by :meth:`Calibration.save` / ``teamstack calibrate``."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such calibration file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CalibrationError(f"{path}: cannot read: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != CALIBRATION_FORMAT:
        raise CalibrationError(f"{path}: not a teamstack calibration file (no format = {CALIBRATION_FORMAT!r})")
    if doc.get("version") != CALIBRATION_VERSION:
        raise CalibrationError(f"{path}: calibration version {doc.get('version')!r} is not supported "
                               f"(this teamstack reads version {CALIBRATION_VERSION})")
    try:
        H = np.array(doc["homography_image_to_floor"], dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-300:
            raise ValueError("homography_image_to_floor must be an invertible 3x3 matrix")
        refs = parse_reference_markers(doc["reference_markers"], f"{path}: reference_markers")
        w, h = (int(v) for v in doc["image_size"])
        return Calibration(homography=H, image_size=(w, h), dictionary=str(doc["dictionary"]), references=refs,
                           rms_px=float(doc["rms_reprojection_px"]), max_px=float(doc["max_reprojection_px"]),
                           rms_floor_m=float(doc["rms_floor_m"]), frames=int(doc.get("frames", 1)),
                           per_marker_px={int(k): float(v) for k, v in doc.get("per_marker_rms_px", {}).items()})
    except CalibrationError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f"{path}: malformed calibration: {exc}") from None


def _gray(frame: np.ndarray) -> np.ndarray:
    a = np.asarray(frame)
    if a.ndim == 2:
        return a if a.dtype == np.uint8 else np.clip(a, 0, 255).astype(np.uint8)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        cv2 = _cv2()
        return cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    raise CalibrationError(f"frame: expected a grayscale (H, W) or colour (H, W, 3) image, got shape {a.shape}")


# ----------------------------------------------------------------------------
# per-frame localization
# ----------------------------------------------------------------------------


@dataclass
class Detections:
    """One frame's localization: per robot (N), in the order of the localizer's robots."""

    poses: np.ndarray        # (N, 3) x, y [m], θ [rad] of the axle centres; NaN unless status OK
    status: np.ndarray       # (N,) int8: OK, MISSING or OUTLIER
    reasons: List[str]       # (N,) '' or why the detection was rejected
    seconds: float           # wall time of the detection [s]


class Localizer:
    """Robot poses from camera frames.

    Parameters
    ----------
    calibration : Calibration
    robots : mapping name -> RobotMarker (the order is the team's order)
    max_speed : float
        Fastest plausible motion of a marker [m/s]; a detection further than
        ``max_speed·Δt + jump_margin`` from the robot's last accepted pose is
        an outlier (Δt since that pose, so a robot seen again after a gap is
        re-acquired).
    max_turn_rate : float
        Likewise for the heading [rad/s] (with ``turn_margin``).
    size_tolerance : float
        A marker whose mean side on the floor differs from its size by more
        than this fraction is an outlier (wrong plane, misread corners).
    """

    def __init__(self, calibration: Calibration, robots: Mapping[str, RobotMarker], *, max_speed: float = 1.0,
                 max_turn_rate: float = 8.0, jump_margin: float = 0.05, turn_margin: float = 0.35,
                 size_tolerance: float = 0.15, refine: str = "subpix") -> None:
        self.calibration = calibration
        self.names = list(robots)
        self.markers = [robots[n] for n in self.names]
        ids = [m.id for m in self.markers]
        if len(set(ids)) != len(ids):
            raise CalibrationError(f"robot markers: ids must be unique, got {ids}")
        ref_ids = {r.id for r in calibration.references}
        clash = sorted(set(ids) & ref_ids)
        if clash:
            raise CalibrationError(f"robot markers: ids {clash} are also reference markers of the calibration")
        self._index = {m.id: i for i, m in enumerate(self.markers)}
        self.detector = make_detector(calibration.dictionary, refine=refine)
        self.H = np.asarray(calibration.homography, dtype=float)
        self.max_speed = float(max_speed)
        self.max_turn_rate = float(max_turn_rate)
        self.jump_margin = float(jump_margin)
        self.turn_margin = float(turn_margin)
        self.size_tolerance = float(size_tolerance)
        self._last: List[Optional[Tuple[float, np.ndarray]]] = [None] * len(self.markers)

    def reset(self) -> None:
        """Forget the last accepted poses (the outlier gate starts afresh)."""
        self._last = [None] * len(self.markers)

    def locate(self, frame: np.ndarray, t: float) -> Detections:
        """Detect the robots' markers in ``frame`` taken at time ``t`` [s]."""
        start = time.perf_counter()
        img = _gray(frame)
        w, h = self.calibration.image_size
        if (img.shape[1], img.shape[0]) != (w, h):
            raise CalibrationError(f"frame size {img.shape[1]}x{img.shape[0]} differs from the calibration's "
                                   f"{w}x{h}")
        corners, ids, _ = self.detector.detectMarkers(img)
        N = len(self.markers)
        poses = np.full((N, 3), np.nan)
        status = np.full(N, MISSING, dtype=np.int8)
        reasons = ["not detected"] * N
        found: Dict[int, List[np.ndarray]] = {}
        if ids is not None:
            for c, mid in zip(corners, ids.ravel().tolist()):
                if mid in self._index:
                    found.setdefault(self._index[mid], []).append(c.reshape(4, 2))
        for i, cs in found.items():
            m = self.markers[i]
            if len(cs) > 1:
                status[i], reasons[i] = OUTLIER, f"marker {m.id} seen {len(cs)} times"
                continue
            x, y, th, side = _pose_from_corners(_apply_h(self.H, cs[0]))
            if abs(side / m.size - 1.0) > self.size_tolerance:
                status[i], reasons[i] = OUTLIER, (f"marker {m.id} measures {side * 1000:.0f} mm on the floor, "
                                                  f"expected {m.size * 1000:.0f} mm")
                continue
            c, s = math.cos(th), math.sin(th)
            ox, oy = m.offset
            pose = np.array([x - c * ox + s * oy, y - s * ox - c * oy, th])
            last = self._last[i]
            if last is not None:
                dt = max(t - last[0], 0.0)
                jump = float(np.hypot(*(pose[:2] - last[1][:2])))
                turn = abs(math.remainder(pose[2] - last[1][2], 2 * math.pi))
                if jump > self.max_speed * dt + self.jump_margin:
                    status[i], reasons[i] = OUTLIER, f"jumped {jump * 1000:.0f} mm in {dt * 1000:.0f} ms"
                    continue
                if turn > self.max_turn_rate * dt + self.turn_margin:
                    status[i], reasons[i] = OUTLIER, f"turned {math.degrees(turn):.0f} deg in {dt * 1000:.0f} ms"
                    continue
            poses[i] = pose
            status[i], reasons[i] = OK, ""
            self._last[i] = (t, pose)
        return Detections(poses=poses, status=status, reasons=reasons, seconds=time.perf_counter() - start)
