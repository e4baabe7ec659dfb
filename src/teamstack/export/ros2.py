"""ROS 2 recordings of a run: an MCAP file or a rosbag2 directory, messages in CDR.

Topics (``<R>`` for each robot, ``<task>`` for each task):

===========================  ==============================  ======================================
topic                        type                            content
===========================  ==============================  ======================================
``/tf``                      tf2_msgs/msg/TFMessage          ``map`` → ``<R>``: axle centre, heading
``/<R>/pose``                geometry_msgs/msg/PoseStamped   the same pose, frame ``map``
``/<R>/cmd_vel``             geometry_msgs/msg/Twist         commanded velocity of the robot's
                                                             controlled point in the ``map`` frame
                                                             (linear.x, linear.y [m/s])
``/tasks/<task>/error``      std_msgs/msg/Float64MultiArray  task error e(t)
``/tasks/<task>/activation`` std_msgs/msg/Float64            activation a(t) in [0, 1]
===========================  ==============================  ======================================

One message per topic per sample, stamped ``start + t`` (header stamps and
log times agree). A robot whose pose was not measured at a sample (a lab
run's missing or rejected detection) has no ``/tf`` entry and no pose
message there. Undefined headings (single integrators) are sent as the
identity rotation.

The MCAP file is written with ``mcap`` + ``mcap-ros2-support`` (its schemas
are the ROS 2 message definitions); the rosbag2 directory with ``rosbags``
(sqlite3 storage, explicit QoS profiles: reliable, volatile, keep-last
depth 10, ``/tf`` depth 100). Both are written under a temporary name and
renamed into place when complete, through teamstack's safe writer
(:mod:`teamstack.results.output`): a file or directory of the user's at the
path is refused, never replaced.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ContextManager, Dict, Optional, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from mcap_ros2.writer import Writer as McapWriter
    from rosbags.interfaces import Qos
    from rosbags.rosbag2 import Writer as BagWriter

from ..errors import ExportError

__all__ = ["FORMATS", "ExportError", "Ros2Recorder", "export_result", "TOPIC_TYPES", "MAP_FRAME"]

FORMATS = ("mcap", "rosbag2")

TF, POSE, TWIST = "tf2_msgs/msg/TFMessage", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Twist"
ARRAY, SCALAR = "std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float64"
TOPIC_TYPES = {"tf": TF, "pose": POSE, "cmd_vel": TWIST, "error": ARRAY, "activation": SCALAR}
MAP_FRAME = "map"


def _typestore():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - the 'lab' extra is missing
        raise ExportError(f"ROS 2 export needs rosbags: pip install 'teamstack[lab]' ({exc})") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def _as_dict(obj: Any) -> Any:
    """A typestore message as nested dicts/lists (what mcap-ros2-support encodes)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _as_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.name != "__msgtype__"}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [_as_dict(v) for v in obj]
    return obj


def topic_name(name: str) -> str:
    """A ROS-legal topic token for a robot or task name."""
    out = "".join(c if (c.isalnum() or c == "_") else "_" for c in name)
    return out if out and not out[0].isdigit() else f"_{out}"


class Ros2Recorder:
    """Writes the samples of a run as ROS 2 messages, one :meth:`write_frame` per sample.

    :meth:`close` finishes the recording and moves it into place;
    :meth:`abort` drops it. Used by :func:`export_result` and, to record while
    running, by :func:`teamstack.lab.live.run_live` (``recorder=``).
    """

    def __init__(self, path: os.PathLike, fmt: str = "mcap", *, start_ns: int = 0) -> None:
        if fmt not in FORMATS:
            raise ExportError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
        self.path = Path(path)
        self.fmt = fmt
        self.start_ns = int(start_ns)
        self.ts = _typestore()
        self._topics: Dict[str, Any] = {}
        self._seq: Dict[str, int] = {}
        self.count = 0
        self._closed = False
        # the shared safe writer: a user's file or directory at `path` is refused, the
        # recording is staged under a temporary name and appears only when complete
        from ..results.output import output_directory, output_file

        self.path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "mcap":
            try:
                from mcap_ros2.writer import Writer as McapWriter
            except ImportError as exc:  # pragma: no cover
                raise ExportError("MCAP export needs mcap-ros2-support: "
                                  f"pip install 'teamstack[lab]' ({exc})") from None
            self._out: ContextManager[Any] = output_file(self.path)
            self._tmp = Path(self._out.__enter__())
            self._fh = open(self._tmp, "wb")
            self._mcap: McapWriter = McapWriter(self._fh)
            self._schemas: Dict[str, Any] = {}
        else:
            from rosbags.rosbag2 import Writer as BagWriter

            self._out = output_directory(self.path, replace=True)
            self._stage = Path(self._out.__enter__())
            self._tmp = self._stage / self.path.name  # rosbags creates the bag directory itself
            self._bag: BagWriter = BagWriter(self._tmp, version=8)
            self._bag.open()

    # ------------------------------------------------------------------ topics
    @staticmethod
    def qos(depth: int) -> Qos:
        """The QoS profile offered on each topic: reliable, volatile, keep-last ``depth``."""
        from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

        zero = QosTime(sec=0, nsec=0)
        return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
                   durability=QosDurability.VOLATILE, deadline=zero, lifespan=zero,
                   liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
                   avoid_ros_namespace_conventions=False)

    def _topic(self, topic: str, msgtype: str) -> Any:
        if topic not in self._topics:
            if self.fmt == "mcap":
                if msgtype not in self._schemas:
                    text, _ = self.ts.generate_msgdef(msgtype, ros_version=2)
                    self._schemas[msgtype] = self._mcap.register_msgdef(msgtype, text)
                self._topics[topic] = self._schemas[msgtype]
            else:
                self._topics[topic] = self._bag.add_connection(
                    topic, msgtype, typestore=self.ts, offered_qos_profiles=[self.qos(100 if topic == "/tf" else 10)])
            self._seq[topic] = 0
        return self._topics[topic]

    def _write(self, topic: str, msgtype: str, msg: Any, t_ns: int) -> None:
        handle = self._topic(topic, msgtype)
        if self.fmt == "mcap":
            self._mcap.write_message(topic=topic, schema=handle, message=_as_dict(msg), log_time=t_ns,
                                     publish_time=t_ns, sequence=self._seq[topic])
        else:
            self._bag.write(handle, t_ns, self.ts.serialize_cdr(msg, msgtype))
        self._seq[topic] += 1
        self.count += 1

    # ------------------------------------------------------------------ samples
    def write_frame(self, t: float, robot_names: Sequence[str], poses: np.ndarray, qdot: np.ndarray,
                    task_names: Sequence[str], errors: Sequence[Optional[np.ndarray]],
                    activations: Sequence[float]) -> None:
        """One sample: poses (N, 3) (NaN = not measured), commanded velocities (N, 2),
        per task its error vector (or None) and activation."""
        T = self.ts.types
        t_ns = self.start_ns + int(round(float(t) * 1e9))
        stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        poses = np.asarray(poses, float)
        qdot = np.asarray(qdot, float)
        transforms = []
        for i, name in enumerate(robot_names):
            x, y, th = (float(v) for v in poses[i])
            if math.isfinite(x) and math.isfinite(y):
                header = T["std_msgs/msg/Header"](stamp=stamp, frame_id=MAP_FRAME)
                rot = (Q(x=0.0, y=0.0, z=math.sin(0.5 * th), w=math.cos(0.5 * th)) if math.isfinite(th)
                       else Q(x=0.0, y=0.0, z=0.0, w=1.0))
                transforms.append(T["geometry_msgs/msg/TransformStamped"](
                    header=header, child_frame_id=name,
                    transform=T["geometry_msgs/msg/Transform"](translation=V(x=x, y=y, z=0.0), rotation=rot)))
                self._write(f"/{topic_name(name)}/pose", POSE, T[POSE](
                    header=header, pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=rot)), t_ns)
            self._write(f"/{topic_name(name)}/cmd_vel", TWIST, T[TWIST](
                linear=V(x=float(qdot[i, 0]), y=float(qdot[i, 1]), z=0.0), angular=V(x=0.0, y=0.0, z=0.0)), t_ns)
        if transforms:
            self._write("/tf", TF, T[TF](transforms=transforms), t_ns)
        for j, name in enumerate(task_names):
            e = errors[j]
            if e is not None:
                data = np.asarray(e, dtype=np.float64).ravel()
                layout = T["std_msgs/msg/MultiArrayLayout"](
                    dim=[T["std_msgs/msg/MultiArrayDimension"](label="row", size=int(data.size),
                                                                stride=int(data.size))],
                    data_offset=0)
                self._write(f"/tasks/{topic_name(name)}/error", ARRAY, T[ARRAY](layout=layout, data=data), t_ns)
            self._write(f"/tasks/{topic_name(name)}/activation", SCALAR, T[SCALAR](data=float(activations[j])), t_ns)

    # ------------------------------------------------------------------ finish
    def close(self) -> Path:
        """Finish the recording and move it into place; returns its path."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            if self.fmt == "mcap":
                self._mcap.finish()
                self._fh.close()
            else:
                self._bag.close()
                for entry in list(self._tmp.iterdir()):  # the bag's files become the output directory's
                    os.replace(entry, self._stage / entry.name)
                self._tmp.rmdir()
        except BaseException as exc:
            self._closed = False
            self.abort(exc)
            raise
        self._out.__exit__(None, None, None)
        return self.path

    @property
    def closed(self) -> bool:
        """Finished (:meth:`close`) or dropped (:meth:`abort`)."""
        return self._closed

    def abort(self, exc: Optional[BaseException] = None) -> None:
        """Drop the recording: nothing is left on disk."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.fmt == "mcap":
                self._fh.close()
            else:
                self._bag.close()
        except Exception:  # noqa: BLE001
            pass
        exc = exc if exc is not None else ExportError("recording dropped")
        try:
            self._out.__exit__(type(exc), exc, exc.__traceback__)
        except BaseException:  # noqa: BLE001 - the staged files are gone either way
            pass

    def __enter__(self) -> "Ros2Recorder":
        return self

    def __exit__(self, exc_type: Optional[type], exc: Optional[BaseException], tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort(exc)


def export_result(result: Any, path: os.PathLike, fmt: str = "mcap", *, start_ns: Optional[int] = None,
                  progress: Optional[Callable[[float], object]] = None) -> Path:
    """Write a result (a :class:`teamstack.SimulationResult` or a result directory) as a ROS 2 recording.

    ``start_ns``: stamp of t = 0 [ns since the epoch]; by default a lab run's
    ``lab.start_unix_ns``, else 0. ``progress(fraction)`` is called as samples are written."""
    from ..results import load_result

    if not hasattr(result, "robot_names"):
        result = load_result(result)
    if start_ns is None:
        lab = result.summary.get("lab")
        start_ns = int(lab.get("start_unix_ns") or 0) if isinstance(lab, dict) else 0
    names, tasks = list(result.robot_names), list(result.task_names)
    K = result.n_samples
    with Ros2Recorder(path, fmt, start_ns=start_ns) as rec:
        for k in range(K):
            rec.write_frame(float(result.t[k]), names, result.pose[k], result.qdot[k], tasks,
                            [result.task_error[n][k] for n in tasks], result.activation[k])
            if progress is not None and (k % 100 == 0 or k == K - 1):
                progress((k + 1) / K)
    return Path(path)
