"""The live loop end to end on the test bench: rendered camera -> localization ->
controller -> fake Creates over pseudo-terminals; its safety behaviour under faults."""

from __future__ import annotations

from typing import Any


import numpy as np
import pytest

pytest.importorskip("cv2")
pytest.importorskip("serial")

import teamstack as ts  # noqa: E402
from teamstack.lab.bench import Effects, build_bench  # noqa: E402
from teamstack.lab.live import DryRunLink, LabError, Safety, run_live  # noqa: E402
from teamstack.lab.localize import MISSING, OK  # noqa: E402
from teamstack.results import load_result  # noqa: E402

W, H = 640, 480      # smaller frames than the benchmark's 1280x720, to keep the test fast
FPS = 30.0
PERIOD = 1.0 / FPS

# Tolerances of the lab run against the pure simulation of Experiment 1
TASK_ERROR_TOL = 0.005     # |e| at tf (circles at 20 s, goals at 46 / 40 s) within 5 mm of the simulation's
CLEARANCE_TOL = 0.015      # minimum obstacle clearance and robot-pair distance within 15 mm
INTRUSION_TOL = 0.010      # and never more than 1 cm inside a safety distance


@pytest.fixture(scope="module")
def exp1():
    return ts.load_scenario("exp1")


@pytest.fixture(scope="module")
def exp1_live(exp1):
    with build_bench(exp1, width=W, height=H, fps=FPS, effects=Effects(blur_sigma=0.6, noise_sigma=2.0)) as bench:
        run = run_live(exp1, bench.source, bench.links)
        fakes = {n: f.drive_commands() for n, f in bench.fakes.items()}
        stops = {n: f.received_stop for n, f in bench.fakes.items()}
    return run, fakes, stops, ts.simulate(exp1)


def test_experiment1_through_the_live_loop_keeps_the_claims_of_the_simulation(exp1_live, exp1):
    run, _, stops, sim = exp1_live
    assert run.status == "completed", run.reason
    live, ref = run.result.summary, sim.summary
    for name in ("circle_R1", "circle_R2", "circle_R3", "goal_R1", "goal_R2", "goal_R3"):
        a, b = live["tasks"][name], ref["tasks"][name]
        assert abs(a["t_at_tf"] - b["t_at_tf"]) <= PERIOD
        assert abs(a["error_at_tf"] - b["error_at_tf"]) <= TASK_ERROR_TOL, name
    ob_live, ob_ref = live["obstacles"]["O1"], ref["obstacles"]["O1"]
    assert abs(ob_live["min_clearance"] - ob_ref["min_clearance"]) <= CLEARANCE_TOL
    assert ob_live["min_clearance"] >= -INTRUSION_TOL
    # the pairs that avoid each other (R1-R2): the same closest approach, footprints outside d_s
    # (footprint: body radius + look-ahead about the controlled point), bodies apart
    robots = {r.name: r for r in exp1.robots}
    for task in (t for t in exp1.tasks if t.kind == "pair_avoidance"):
        pair = set(task.robots)
        p_live = next(p for p in live["robot_pairs"] if set(p["robots"]) == pair)
        p_ref = next(p for p in ref["robot_pairs"] if set(p["robots"]) == pair)
        assert abs(p_live["min_distance"] - p_ref["min_distance"]) <= CLEARANCE_TOL
        foot = sum(robots[n].radius + robots[n].lookahead for n in pair)
        assert p_live["min_distance"] - foot >= task.params["safety_distance"] - INTRUSION_TOL
        assert p_live["min_body_clearance"] > 0.0
    assert all(stops.values())


def test_the_loop_ran_at_the_camera_rate_on_every_frame(exp1_live):
    run, fakes, _, _ = exp1_live
    r = run.result
    lab = r.summary["lab"]
    assert lab["frames"] == int(50 * FPS) + 1 and lab["dropped_frames"] == 0
    assert lab["frame_rate_hz"] == pytest.approx(FPS)
    assert np.allclose(np.diff(r.t), PERIOD)
    for name in ("grab", "localize", "control", "send", "total"):
        assert lab["latency"][name]["median_ms"] > 0
    assert lab["pose_status_counts"]["R1"]["ok"] == lab["frames"]
    # one Drive Direct per frame per robot, then the final stop
    for cmds in fakes.values():
        assert len(cmds) == lab["frames"] + 1


def test_wheel_speeds_sent_are_the_simulators_mapping_of_the_commands(exp1_live, exp1):
    from teamstack import _core
    from teamstack.sim import robot_params

    run, fakes, _, _ = exp1_live
    r = run.result
    params = [robot_params(s) for s in exp1.robots]
    sent = r.extra["wheel_speeds"]
    for k in (0, 100, 700, 1400):
        for i, name in enumerate(r.robot_names):
            w = _core.wheel_speeds(params[i], float(r.pose[k, i, 2]), r.qdot[k, i])
            assert np.allclose(sent[k, i], np.round(np.asarray(w) * 1000) / 1000, atol=1e-12)
            assert fakes[name][k].data == tuple(int(v) for v in np.round(sent[k, i] * 1000))
    assert np.max(np.abs(sent)) <= 0.5  # the preset's wheel limit
    # measured poses: the controlled point of the measured pose is what the controller got
    for i in range(3):
        qp = np.array([_core.controlled_point(params[i], r.pose[k, i]) for k in range(0, r.n_samples, 97)])
        assert np.allclose(qp, r.q[::97, i], atol=1e-12)


def test_a_lab_run_is_a_result(exp1_live, tmp_path):
    run, _, _, _ = exp1_live
    out = run.result.save(tmp_path / "lab")
    back = load_result(out)
    assert np.array_equal(back.q, run.result.q) and np.array_equal(back.pose, run.result.pose, equal_nan=True)
    assert set(back.extra) == set(run.result.extra)
    for k, v in run.result.extra.items():
        assert np.array_equal(back.extra[k], v, equal_nan=True), k
    assert back.summary["lab"]["status"] == "completed"


@pytest.fixture(scope="module")
def drive():
    """Two robots crossing the arena at the wheel limit (0.5 m/s)."""
    from pathlib import Path

    return ts.load_scenario(Path(__file__).parent / "data" / "scenarios" / "lab_drive.yaml")


def _drives(fake):
    return [(c.t, c.data) for c in fake.drive_commands()]


def test_hidden_marker_stops_that_robot_within_the_stated_time(drive):
    safety = Safety(stale_frames=3, lost_frames=40, decel=1.0)
    k0, n_hidden = 30, 30     # B's marker hidden for 30 frames (1 s) from frame 30 (t = 1 s)

    def effects(k, t):
        return Effects(hidden=(1,) if k0 <= k < k0 + n_hidden else ())

    with build_bench(drive, width=W, height=H, effects=effects) as bench:
        run = run_live(drive, bench.source, bench.links, duration=2.5, safety=safety)
        r2 = _drives(bench.fakes["B"])
        r1 = _drives(bench.fakes["A"])
    assert run.status == "completed"
    r = run.result
    status = r.extra["pose_status"][:, 1]
    assert np.all(status[k0:k0 + n_hidden] == MISSING) and np.all(status[:k0] == OK)
    assert np.all(np.isnan(r.pose[k0:k0 + n_hidden, 1]))
    t_last_seen = (k0 - 1) * PERIOD
    speed = max(abs(v) for v in r2[k0 - 1][1]) / 1000
    assert speed == pytest.approx(0.5)  # it was driving at the wheel limit
    assert np.all(r.saturated[:10] == 2) and r.summary["saturation"]["ticks"] >= 10
    bound = safety.stop_time(PERIOD, speed)
    t_stop = next(t for t, d in r2 if t > t_last_seen and d == (0, 0))
    assert t_stop - t_last_seen <= bound + 1e-9
    # the stop respects the deceleration (1 mm/s rounding of the OI)
    ramp = [d for t, d in r2 if t_last_seen <= t <= t_stop]
    steps = np.abs(np.diff(np.array(ramp, float), axis=0)).max(axis=1) / 1000
    assert np.all(steps <= safety.decel * PERIOD + 0.0015)
    # the others kept going, R2 resumed once seen again
    assert any(d != (0, 0) for t, d in r1 if t_last_seen < t < t_stop)
    assert any(d != (0, 0) for t, d in r2 if t > (k0 + n_hidden + 1) * PERIOD)
    assert np.any(r.extra["stopping"][:, 1]) and not np.any(r.extra["stopping"][:, 0])


def test_robot_lost_longer_stops_the_team(exp1):
    safety = Safety(stale_frames=3, lost_frames=12)
    with build_bench(exp1, width=W, height=H,
                     effects=lambda k, t: Effects(hidden=(2,) if k >= 30 else ())) as bench:
        run = run_live(exp1, bench.source, bench.links, duration=10.0, safety=safety)
        stops = [f.received_stop for f in bench.fakes.values()]
        last = [f.drive_commands()[-2].data for f in bench.fakes.values()]
    assert run.status == "team_stop" and "R3 lost for 13 frames" in run.reason
    assert run.result.t[-1] < 3.0 and all(stops)
    assert all(d == (0, 0) for d in last)  # everyone ramped to zero before the final stop


def test_port_that_stops_accepting_writes_stops_the_others(exp1):
    with build_bench(exp1, width=W, height=H) as bench:
        def fault(k, t):
            if k == 20:
                bench.fakes["R2"].stall()

        run = run_live(exp1, bench.source, bench.links, duration=3.0, on_frame=fault)
        stops = {n: f.received_stop for n, f in bench.fakes.items() if n != "R2"}
    assert run.status == "link_failure" and "R2" in run.reason and "does not accept writes" in run.reason
    assert run.stopped == {"R1": True, "R2": False, "R3": True}
    assert all(stops.values())
    assert any("R2" == e[1] and "link failed" in e[2] for e in run.events)


def test_unplugged_robot_stops_the_others(exp1):
    with build_bench(exp1, width=W, height=H) as bench:
        run = run_live(exp1, bench.source, bench.links, duration=3.0,
                       on_frame=lambda k, t: bench.fakes["R1"].unplug() if k == 10 else None)
        stops = [bench.fakes[n].received_stop for n in ("R2", "R3")]
    assert run.status == "link_failure" and "Input/output error" in run.reason and all(stops)


def test_ctrl_c_mid_run_stops_every_robot_and_closes_the_ports(exp1):
    def interrupt(k, t):
        if k == 25:
            raise KeyboardInterrupt

    with build_bench(exp1, width=W, height=H) as bench:
        run = run_live(exp1, bench.source, bench.links, duration=5.0, on_frame=interrupt)
        stops = [f.received_stop for f in bench.fakes.values()]
        tails = [[c.name for c in f.commands[-2:]] for f in bench.fakes.values()]
        open_ = [link.is_open for link in bench.links.values()]
    assert run.status == "interrupted" and run.result.n_samples == 26
    assert all(stops) and not any(open_)
    assert all(t == ["drive_direct", "start"] for t in tails)  # zero drive, then back to Passive mode


def test_a_second_ctrl_c_while_stopping_does_not_cut_the_stops_short(exp1):
    import os
    import signal

    from teamstack.lab.oi import CreateLink

    class Impatient(CreateLink):
        def stop(self):
            os.kill(os.getpid(), signal.SIGINT)  # the user presses Ctrl-C again
            super().stop()

    with build_bench(exp1, width=W, height=H) as bench:
        links = {n: Impatient(f.port, "create1", name=n) for n, f in bench.fakes.items()}
        run = run_live(exp1, bench.source, links, duration=5.0,
                       on_frame=lambda k, t: (_ for _ in ()).throw(KeyboardInterrupt) if k == 10 else None)
        stops = [f.received_stop for f in bench.fakes.values()]
    assert run.status == "interrupted" and all(stops) and all(run.stopped.values())
    assert any("held until every stop was sent" in e[2] for e in run.events)


def test_any_exception_stops_every_robot_then_propagates(exp1):
    def boom(k, t):
        if k == 5:
            raise RuntimeError("user callback failed")

    with build_bench(exp1, width=W, height=H) as bench:
        with pytest.raises(RuntimeError, match="user callback failed"):
            run_live(exp1, bench.source, bench.links, duration=5.0, on_frame=boom)
        assert all(f.received_stop for f in bench.fakes.values())


def test_dry_run_sends_nothing(exp1):
    with build_bench(exp1, width=W, height=H) as bench:
        run = run_live(exp1, bench.source, {}, duration=1.0, dry_run=True)
        received = [f.bytes_received for f in bench.fakes.values()]
    assert received == [0, 0, 0]
    assert run.status == "completed" and run.result.summary["lab"]["dry_run"] is True
    assert np.any(run.result.extra["wheel_speeds"] != 0)  # what would have been sent


def test_configuration_errors(exp1):
    with build_bench(exp1, width=W, height=H) as bench:
        with pytest.raises(LabError, match=r"no robot link for \['R3'\]"):
            run_live(exp1, bench.source, {"R1": DryRunLink("R1"), "R2": DryRunLink("R2")})
        with pytest.raises(LabError, match="no such robots"):
            run_live(exp1, bench.source, {"R9": DryRunLink("R9")}, dry_run=True)
        with pytest.raises(LabError, match="lost_frames"):
            run_live(exp1, bench.source, {}, dry_run=True, safety=Safety(stale_frames=5, lost_frames=5))
        assert all(f.bytes_received == 0 for f in bench.fakes.values())


def test_robot_never_seen_is_an_error_and_nothing_moves(exp1):
    with build_bench(exp1, width=W, height=H, effects=Effects(hidden=(0,))) as bench:
        with pytest.raises(LabError, match=r"robots \['R1'\] not seen in the first 10 frames"):
            run_live(exp1, bench.source, bench.links, safety=Safety(acquire_frames=10))
        assert all(f.received_stop for f in bench.fakes.values())
        assert all(d.data == (0, 0) for f in bench.fakes.values() for d in f.drive_commands())


def test_result_extra_arrays_are_checked_and_round_trip(tmp_path):
    from teamstack.errors import ShapeError
    from teamstack.results import SimulationResult

    base: dict[str, Any] = dict(t=[0.0, 0.1, 0.2], q=np.zeros((3, 1, 2)), qdot=np.zeros((3, 1, 2)), robot_names=["A"])
    with pytest.raises(ShapeError, match=r"extra\['w'\]: expected a numeric array of shape \(K, ...\) with K = 3"):
        SimulationResult(**base, extra={"w": np.zeros(2)})
    r = SimulationResult(**base, extra={"w": np.arange(6.0).reshape(3, 2), "n": np.array([1, 2, 3])},
                         extra_summary={"lab": {"status": "completed"}})
    back = load_result(r.save(tmp_path / "r"))
    assert np.array_equal(back.extra["w"], r.extra["w"]) and back.extra["n"].dtype.kind == "i"
    assert back.summary["lab"] == {"status": "completed"}


def test_live_run_records_ros2_messages_directly(drive, tmp_path):
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from teamstack.export import Ros2Recorder

    rec = Ros2Recorder(tmp_path / "live.mcap", "mcap", start_ns=1_700_000_000_000_000_000)
    with build_bench(drive, width=W, height=H,
                     effects=lambda k, t: Effects(hidden=(0,) if k in (5, 6) else ())) as bench:
        run = run_live(drive, bench.source, bench.links, duration=0.5, recorder=rec)
    r = run.result
    poses, twists = [], []
    with open(tmp_path / "live.mcap", "rb") as fh:
        for _, channel, message, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic == "/A/pose":
                poses.append((message.log_time, msg.pose.position.x, msg.pose.position.y))
            elif channel.topic == "/A/cmd_vel":
                twists.append((msg.linear.x, msg.linear.y))
    seen = ~np.isnan(r.pose[:, 0, 0])
    assert list(np.nonzero(~seen)[0]) == [5, 6]   # not measured: no pose message
    assert [p[0] for p in poses] == [1_700_000_000_000_000_000 + int(round(t * 1e9)) for t in r.t[seen]]
    assert np.array_equal(np.array([p[1:] for p in poses]), r.pose[seen, 0, :2])
    assert np.array_equal(np.array(twists), r.qdot[:, 0])
