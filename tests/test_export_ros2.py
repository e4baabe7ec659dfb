"""ROS 2 exports read back with the reader libraries, against trajectory.npz."""

from __future__ import annotations

import math
from typing import Any, cast
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")

import teamstack as ts  # noqa: E402
from teamstack.export import ExportError, Ros2Recorder, export_result  # noqa: E402
from teamstack.results import SimulationResult, load_result  # noqa: E402

DATA = Path(__file__).parent / "data" / "scenarios"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    sc = ts.load_scenario(DATA / "lab_drive.yaml")
    out = tmp_path_factory.mktemp("res") / "run"
    ts.simulate(sc).save(out)
    return out


def _read_mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[Any]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert schema is not None
            out.setdefault(channel.topic, []).append((message.log_time, schema.name, msg))
    return out


def _read_bag(path):
    from rosbags.interfaces import ConnectionExtRosbag2
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    out: dict[str, list[Any]] = {}
    qos: dict[str, Any] = {}
    with Reader(path) as reader:
        for conn in reader.connections:
            qos[conn.topic] = cast(ConnectionExtRosbag2, conn.ext).offered_qos_profiles
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, conn.msgtype, store.deserialize_cdr(raw, conn.msgtype)))
    return out, qos


def _yaw(q):
    return 2.0 * math.atan2(q.z, q.w)


def _check(topics, npz_path, type_names):
    z = np.load(npz_path)
    t, pose, qdot, act = z["t"], z["pose"], z["qdot"], z["activation"]
    robots = [str(s) for s in z["robot_names"]]
    tasks = [str(s) for s in z["task_names"]]
    K = len(t)
    stamps = np.array([int(round(v * 1e9)) for v in t])
    tf = topics["/tf"]
    assert len(tf) == K and {m[1] for m in tf} == {type_names["tf"]}
    for k, (log_time, _, msg) in enumerate(tf):
        assert log_time == stamps[k]
        for i, tr in enumerate(msg.transforms):
            assert tr.header.frame_id == "map" and tr.child_frame_id == robots[i]
            assert tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec == stamps[k]
            assert tr.transform.translation.x == pose[k, i, 0] and tr.transform.translation.y == pose[k, i, 1]
            assert abs(math.remainder(_yaw(tr.transform.rotation) - pose[k, i, 2], 2 * math.pi)) < 1e-12
    for i, r in enumerate(robots):
        ps = topics[f"/{r}/pose"]
        got = np.array([[m.pose.position.x, m.pose.position.y, _yaw(m.pose.orientation)] for _, _, m in ps])
        assert np.array_equal(got[:, :2], pose[:, i, :2])
        assert np.max(np.abs(np.remainder(got[:, 2] - pose[:, i, 2] + np.pi, 2 * np.pi) - np.pi)) < 1e-12
        tw = np.array([[m.linear.x, m.linear.y] for _, _, m in topics[f"/{r}/cmd_vel"]])
        assert np.array_equal(tw, qdot[:, i])
    for j, n in enumerate(tasks):
        err = np.array([list(m.data) for _, _, m in topics[f"/tasks/{n}/error"]])
        assert np.array_equal(err, z[f"error__{n}"])
        a = np.array([m.data for _, _, m in topics[f"/tasks/{n}/activation"]])
        assert np.array_equal(a, act[:, j])
        assert [lt for lt, _, _ in topics[f"/tasks/{n}/activation"]] == list(stamps)


def test_mcap_export_reads_back_as_the_trajectory(saved, tmp_path):
    path = export_result(saved, tmp_path / "run.mcap", "mcap")
    topics = _read_mcap(path)
    _check(topics, saved / "trajectory.npz",
           {"tf": "tf2_msgs/msg/TFMessage"})
    assert {m[1] for m in topics["/A/pose"]} == {"geometry_msgs/msg/PoseStamped"}
    assert {m[1] for m in topics["/A/cmd_vel"]} == {"geometry_msgs/msg/Twist"}
    assert {m[1] for m in topics["/tasks/goal_A/error"]} == {"std_msgs/msg/Float64MultiArray"}


def test_rosbag2_export_reads_back_as_the_trajectory_with_explicit_qos(saved, tmp_path):
    path = export_result(load_result(saved), tmp_path / "bag", "rosbag2")
    assert (path / "metadata.yaml").is_file()
    topics, qos = _read_bag(path)
    _check(topics, saved / "trajectory.npz", {"tf": "tf2_msgs/msg/TFMessage"})
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability

    for topic, profiles in qos.items():
        assert len(profiles) == 1
        p = profiles[0]
        assert p.history == QosHistory.KEEP_LAST and p.reliability == QosReliability.RELIABLE
        assert p.durability == QosDurability.VOLATILE and p.depth == (100 if topic == "/tf" else 10)
    from teamstack.results.output import MANIFEST

    assert sorted(p.name for p in tmp_path.iterdir() if p.name != MANIFEST) == ["bag"]  # no temporary left behind


def test_unmeasured_poses_have_no_messages(tmp_path):
    K = 4
    pose = np.zeros((K, 2, 3))
    pose[:, 1, 0] = 1.0
    pose[2, 1] = np.nan  # robot B not measured at sample 2
    r = SimulationResult(t=np.arange(K) * 0.1, q=pose[:, :, :2], qdot=np.ones((K, 2, 2)), pose=pose,
                         robot_names=["A", "B"])
    topics = _read_mcap(export_result(r, tmp_path / "x.mcap"))
    assert [len(m.transforms) for _, _, m in topics["/tf"]] == [2, 2, 1, 2]
    assert [lt for lt, _, _ in topics["/B/pose"]] == [0, 100_000_000, 300_000_000]
    assert len(topics["/B/cmd_vel"]) == K


def test_existing_output_and_bad_format_are_refused(saved, tmp_path):
    from teamstack.errors import OutputPathError

    target = tmp_path / "mine.mcap"
    target.write_text("user data")
    with pytest.raises(OutputPathError):
        export_result(saved, target)
    assert target.read_text() == "user data"
    mine = tmp_path / "mybag"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(OutputPathError):
        export_result(saved, mine, "rosbag2")
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    # a recording teamstack wrote may be written again
    again = export_result(saved, tmp_path / "run.mcap")
    assert export_result(saved, again) == again
    with pytest.raises(ExportError, match="format: expected one of mcap, rosbag2"):
        export_result(saved, tmp_path / "x", "bag1")


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2"])
def test_a_failed_export_leaves_nothing(tmp_path, fmt):
    with pytest.raises(RuntimeError):
        with Ros2Recorder(tmp_path / "rec", fmt) as rec:
            rec.write_frame(0.0, ["A"], np.zeros((1, 3)), np.zeros((1, 2)), [], [], [])
            raise RuntimeError("interrupted")
    assert [p.name for p in tmp_path.iterdir()] == []
