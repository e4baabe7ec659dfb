"""The lab's subcommands of the ``teamstack`` command line: calibrate, live, export.

    teamstack calibrate SOURCE... --markers FILE [--out calibration.json] [--frames N]
    teamstack live SCENARIO --calibration FILE --camera 0 --robot R1=/dev/ttyUSB0 ... [--dry-run] [--out DIR]
    teamstack export RESULT --format mcap|rosbag2 [--out PATH]

``live`` exits with 0 when the run ended normally, 3 when it ended with a
safety stop (a robot lost, a link failed: the result is still written), 130
on Ctrl-C (after every robot was sent stop and the result was written).
Heavy modules (OpenCV, pyserial, the ROS 2 libraries) are imported inside
the commands.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any, Dict, Iterator, List

import numpy as np

from ..errors import TeamstackError

EXIT_SAFETY_STOP = 3
EXIT_INTERRUPTED = 130
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm")


def add_commands(sub: Any) -> None:
    """Add the lab's subcommands to the ``teamstack`` argument parser's subparsers."""
    p = sub.add_parser("calibrate", help="floor homography from reference markers (image, video or camera)")
    p.add_argument("source", nargs="+", metavar="SOURCE",
                   help="image file(s), a video file, or a camera number")
    p.add_argument("--markers", required=True, metavar="FILE",
                   help="YAML with 'reference_markers: [{id, position: [x, y], size}, ...]' (and 'dictionary')")
    p.add_argument("--out", default="calibration.json", metavar="FILE", help="calibration file (default: %(default)s)")
    p.add_argument("--frames", type=int, default=30, metavar="N",
                   help="frames to average from a video or camera (default: %(default)s)")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("live", help="run a scenario on real robots: camera -> controller -> robots")
    p.add_argument("scenario", metavar="SCENARIO", help="bundled scenario name or path to a YAML file")
    p.add_argument("--calibration", required=True, metavar="FILE", help="written by 'teamstack calibrate'")
    p.add_argument("--camera", default="0", metavar="CAM", help="camera number or video file (default: 0)")
    p.add_argument("--robot", action="append", default=[], metavar="NAME=PORT",
                   help="serial port of a robot, e.g. R1=/dev/ttyUSB0 (once per robot)")
    p.add_argument("--model", default="create1", choices=["create1", "create2"],
                   help="robot model on the Open Interface (default: %(default)s)")
    p.add_argument("--mode", default="safe", choices=["safe", "full"], help="OI mode (default: %(default)s)")
    p.add_argument("--marker", action="append", default=[], metavar="NAME=ID",
                   help="marker id of a robot (default: robots get ids 0, 1, ... in the scenario's order)")
    p.add_argument("--marker-size", type=float, default=0.2, metavar="M",
                   help="side of the robots' markers [m] (default: %(default)s)")
    p.add_argument("--duration", type=float, metavar="S", help="run time [s] (default: the scenario's)")
    p.add_argument("--dry-run", action="store_true", help="run on the camera without sending anything")
    p.add_argument("--stale-frames", type=int, default=3, metavar="N",
                   help="a pose older than N frames stops that robot (default: %(default)s)")
    p.add_argument("--lost-frames", type=int, default=15, metavar="N",
                   help="a robot lost for more than N frames stops the team (default: %(default)s)")
    p.add_argument("--on-lost", default="stop_team", choices=["stop_team", "stop_robot"],
                   help="what a lost robot does to the others (default: %(default)s)")
    p.add_argument("--decel", type=float, default=1.0, metavar="A",
                   help="wheel deceleration of safety stops [m/s^2] (default: %(default)s)")
    p.add_argument("--out", metavar="DIR", help="result directory (default: results/<scenario>-live)")
    p.add_argument("--record", metavar="FILE", help="also record ROS 2 messages while running (.mcap)")
    p.add_argument("--quiet", action="store_true", help="no per-second latency log")
    p.set_defaults(func=_cmd_live)

    p = sub.add_parser("export", help="write a result as a ROS 2 recording (MCAP or rosbag2)")
    p.add_argument("directory", metavar="RESULT", help="result directory (of 'teamstack run' or 'teamstack live')")
    p.add_argument("--format", required=True, choices=["mcap", "rosbag2"], help="recording format")
    p.add_argument("--out", metavar="PATH", help="output file/directory (default: RESULT/run.mcap or RESULT/rosbag2)")
    p.set_defaults(func=_cmd_export)


# ----------------------------------------------------------------------------


def _read(cap: Any, n: int) -> Iterator[np.ndarray]:
    """Up to n frames of an opened cv2.VideoCapture, which is released at the end."""
    try:
        for _ in range(n):
            ok, img = cap.read()
            if not ok:
                break
            yield img
    finally:
        cap.release()


def _frames(sources: List[str], n: int) -> Iterator[np.ndarray]:
    import cv2

    if len(sources) == 1 and sources[0].isdigit():
        cap = cv2.VideoCapture(int(sources[0]))
        if not cap.isOpened():
            raise TeamstackError(f"camera {sources[0]}: cannot open")
        yield from _read(cap, n)
        return
    for s in sources:
        path = Path(s)
        if not path.is_file():
            raise TeamstackError(f"{path}: no such file")
        if path.suffix.lower() in _IMAGE_SUFFIXES:
            img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise TeamstackError(f"{path}: not a readable image")
            yield img
        else:
            cap = cv2.VideoCapture(str(path))
            if not cap.isOpened():
                raise TeamstackError(f"{path}: not a readable image or video")
            yield from _read(cap, n)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from .localize import calibrate, load_reference_file

    refs, dictionary_name = load_reference_file(args.markers)
    if args.frames < 1:
        raise TeamstackError(f"--frames: expected at least 1, got {args.frames}")
    cal = calibrate(_frames(args.source, args.frames), refs, dictionary_name=dictionary_name)
    cal.save(args.out)
    worst = max(cal.per_marker_px.items(), key=lambda kv: kv[1])
    print(f"calibrated from {cal.frames} frame(s), {len(cal.references)} of {len(refs)} reference markers: "
          f"reprojection error RMS {cal.rms_px:.3f} px (max {cal.max_px:.3f} px, worst marker {worst[0]} "
          f"{worst[1]:.3f} px), {cal.rms_floor_m * 1000:.2f} mm RMS on the floor")
    print(f"wrote {args.out}")
    return 0


def _pairs(items: List[str], what: str) -> Dict[str, str]:
    out: Dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise TeamstackError(f"--{what} {item!r}: expected NAME=VALUE")
        if name in out:
            raise TeamstackError(f"--{what}: robot {name!r} given twice")
        out[name] = value
    return out


def _cmd_live(args: argparse.Namespace) -> int:
    import teamstack as ts

    from .live import CameraPoseSource, OpenCVCamera, Safety, run_live
    from .localize import Localizer, RobotMarker, load_calibration
    from .oi import CreateLink

    scenario = ts.load_scenario(args.scenario)
    names = [r.name for r in scenario.robots]
    ports = _pairs(args.robot, "robot")
    ids = _pairs(args.marker, "marker")
    for flag, given in (("robot", ports), ("marker", ids)):
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise TeamstackError(f"--{flag}: no robot {unknown} in scenario {scenario.name!r} (robots: {names})")
    if not args.dry_run and sorted(ports) != sorted(names):
        raise TeamstackError(f"--robot: give a port for every robot ({', '.join(names)}), or use --dry-run; "
                             f"missing: {[n for n in names if n not in ports]}")
    markers = {}
    for i, n in enumerate(names):
        try:
            mid = int(ids.get(n, i))
        except ValueError:
            raise TeamstackError(f"--marker {n}={ids[n]}: expected an integer marker id") from None
        markers[n] = RobotMarker(mid, float(args.marker_size))
    cal = load_calibration(args.calibration)
    safety = Safety(stale_frames=args.stale_frames, lost_frames=args.lost_frames, on_lost=args.on_lost,
                    decel=args.decel)
    safety.validate()
    localizer = Localizer(cal, markers)
    links = {} if args.dry_run else {n: CreateLink(ports[n], args.model, mode=args.mode, name=n) for n in names}
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}-live"
    if out.exists() and not out.is_dir():
        raise TeamstackError(f"{out}: exists and is not a directory")
    camera = OpenCVCamera(int(args.camera) if str(args.camera).isdigit() else args.camera)
    recorder = None
    if args.record:
        from ..export import Ros2Recorder

        try:
            recorder = Ros2Recorder(args.record, "mcap", start_ns=time.time_ns())
        except BaseException:
            camera.close()
            raise
    if not args.quiet:
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    try:
        run = run_live(scenario, CameraPoseSource(camera, localizer), links, duration=args.duration, safety=safety,
                       dry_run=args.dry_run, recorder=recorder)
    except BaseException:
        if recorder is not None and not recorder.closed:
            recorder.abort()  # refused before it started: no recording is left behind
        camera.close()
        raise
    if run.result is not None:
        run.result.save(out)
        lab = run.result.summary["lab"]
        lat = lab["latency"]["total"]
        print(f"{scenario.name}: {lab['frames']} frames at {lab['frame_rate_hz'] or 0:.1f} Hz, "
              f"{lab['dropped_frames']} dropped; latency median {lat['median_ms'] or 0:.1f} ms, "
              f"p99 {lat['p99_ms'] or 0:.1f} ms")
        print(f"wrote {out}" + (f" and {args.record}" if args.record else ""))
    print(f"{run.status}: {run.reason}; stop sent to " +
          (", ".join(n for n, s in run.stopped.items() if s) or "no robot (dry run)"))
    if run.status == "interrupted":
        return EXIT_INTERRUPTED
    return 0 if run.status in ("completed", "source_ended") else EXIT_SAFETY_STOP


def _cmd_export(args: argparse.Namespace) -> int:
    from ..export import export_result
    from ..results import load_result

    result = load_result(args.directory)
    default = "run.mcap" if args.format == "mcap" else "rosbag2"
    out = Path(args.out) if args.out else Path(args.directory) / default
    export_result(result, out, args.format)
    print(f"wrote {out} ({args.format}, {result.n_samples} samples, {result.n_robots} robots, "
          f"{result.n_tasks} tasks)")
    return 0
