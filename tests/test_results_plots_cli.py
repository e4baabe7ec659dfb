"""Results container, figures, animation and command-line tool.

Results, figures and animation run on synthetic arrays built in the tests,
with expected numbers computed independently of teamstack; the command-line
tests run real small scenarios through the real simulator.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import re
import sys
from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from teamstack import cli
from teamstack.errors import InvalidArgumentError, ShapeError, TeamstackError
from teamstack.results import SimulationResult, load_result
from teamstack.results.output import MANIFEST


# ---------------------------------------------------------------------------
# synthetic results
# ---------------------------------------------------------------------------

DT = 0.05
T_END = 10.0
T_JUMP = 5.0  # R1 turns from +x to +y here (a velocity jump)
SPEED = 0.5
OBST = np.array([3.0, 1.0])
SAFETY = 0.3
R2_POS = np.array([0.0, 2.0])
GOAL_T0, GOAL_TF, GOAL_DELTA, GOAL_ALPHA0 = 0.0, 4.0, 0.01, 0.1
GOAL_E0 = np.array([3.0, 4.0])  # norm 5


def _zeta(t, t0, tf):
    s = np.clip((t - t0) / (tf - t0), 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _cosine_window(t, on, off, ramp):
    """0 -> 1 over [on, on+ramp], 1 -> 0 over [off, off+ramp] (cosine)."""
    up = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - on) / ramp, 0, 1))
    down = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - off) / ramp, 0, 1))
    return up * (1 - down)


def simple_result(**overrides) -> SimulationResult:
    """R1 goes along +x at 0.5 m/s until 5 s, then along +y; R2 stays still.

    Known facts (worked out by hand):
    * velocity jump ‖(0, .5) − (.5, 0)‖ = √0.5 at t = 5 s, robot R1;
    * R1 passes the obstacle at (3, 1) closest at (2.5, 1), t = 7 s: d = 0.5;
    * R1–R2 closest at t = 0: both at x = 0, d = 2.
    """
    t = np.round(np.arange(0.0, T_END + DT / 2, DT), 10)
    K = t.size
    x1 = SPEED * np.minimum(t, T_JUMP)
    y1 = SPEED * np.maximum(t - T_JUMP, 0.0)
    q = np.zeros((K, 2, 2))
    q[:, 0, 0], q[:, 0, 1] = x1, y1
    q[:, 1, :] = R2_POS
    qdot = np.zeros((K, 2, 2))
    qdot[t < T_JUMP, 0, 0] = SPEED
    qdot[t >= T_JUMP, 0, 1] = SPEED
    pose = np.zeros((K, 2, 3))
    pose[:, :, :2] = q
    pose[:, 0, 2] = np.where(t < T_JUMP, 0.0, np.pi / 2)
    pose[:, 1, 2] = np.nan

    # TBG goal error: closed form of Lemma 1
    factor = np.exp(-GOAL_ALPHA0 * (t - GOAL_T0)) * (1 - _zeta(t, GOAL_T0, GOAL_TF) + GOAL_DELTA) / (1 + GOAL_DELTA)
    e_goal = GOAL_E0[None, :] * factor[:, None]
    e_obst = (np.linalg.norm(q[:, 0] - OBST, axis=1) - SAFETY)[:, None]
    act = np.ones((K, 2))
    act[:, 0] = _cosine_window(t, 6.0, 8.0, 0.5)
    gain = np.full((K, 2), np.nan)
    gain[:, 1] = GOAL_ALPHA0 + 1.0  # any values
    step = np.full(K, 100e-6)
    step[[10, 20]] = 1e-3
    kwargs: dict[str, Any] = dict(
        t=t,
        q=q,
        qdot=qdot,
        pose=pose,
        robot_names=["R1", "R2"],
        task_names=["avoid_O1", "goal_R1"],
        task_levels=[1, 2],
        task_kinds=["obstacle", "goal"],
        task_robots=[["R1"], ["R1"]],
        task_error={"avoid_O1": e_obst, "goal_R1": e_goal},
        activation=act,
        gain=gain,
        tbg_tf=[None, GOAL_TF],
        tbg_t0=[None, GOAL_T0],
        delta=[None, GOAL_DELTA],
        tbg_alpha0=[None, GOAL_ALPHA0],
        obstacle_names=["O1"],
        obstacle_position=np.broadcast_to(OBST, (K, 1, 2)),
        obstacle_safety=[SAFETY],
        step_wall_time=step,
        solve_count=np.where(act[:, 0] * (1 - act[:, 0]) > 0, 2, 1),
        scenario={"name": "simple", "dt": DT, "note": (1, 2)},
        geometry={"targets": [{"robot": "R1", "position": (2.5, 2.5)}]},
    )
    kwargs.update(overrides)
    return SimulationResult(**kwargs)


def team_result() -> SimulationResult:
    """Six differential-drive robots converging to a hexagon around a moving
    centroid, with a moving obstacle, TBG tasks and smooth transitions (all
    synthetic: shapes and plausibility, not a controller)."""
    rng = np.random.default_rng(3)
    N, dt, T = 6, 1 / 30, 20.0
    t = np.arange(0.0, T + dt / 2, dt)
    K = t.size
    goal_c, R = np.array([2.0, 1.5]), 0.8
    start = rng.uniform(-2.5, 0.5, size=(N, 2))
    ang = np.pi / 2 + 2 * np.pi * np.arange(N) / N
    final = goal_c + R * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    z = _zeta(t, 0.0, 12.0)
    q = start[None] + z[:, None, None] * (final - start)[None]
    bump = np.exp(-(((t - 6.0) / 1.2) ** 2))
    q[:, 3, 1] += 0.35 * bump
    qdot = np.gradient(q, t, axis=0)
    theta = np.arctan2(qdot[..., 1], qdot[..., 0])
    b = 0.1
    pose = np.concatenate([q - b * np.stack([np.cos(theta), np.sin(theta)], -1), theta[..., None]], axis=-1)
    names = [f"R{i + 1}" for i in range(N)]
    task_names = ["avoid_O1_R4", "variance", "adjacent", "mean"]
    cen = q.mean(axis=1)
    dev = q - cen[:, None, :]
    e_var = (dev**2).mean(axis=1) - R**2 / 2
    adjacent_sq = np.sum(np.diff(q, axis=1, append=q[:, :1]) ** 2, axis=(1, 2))
    e_adj = (adjacent_sq / 2 - 2 * N * R**2 * np.sin(np.pi / N) ** 2 / 2)[:, None]
    e_mean = cen - goal_c
    obst = np.stack([np.linspace(0.2, 0.9, K), np.full(K, -0.2)], axis=1)[:, None, :]
    e_obs = (np.linalg.norm(q[:, 3] - obst[:, 0], axis=1) - 0.3)[:, None]
    act = np.ones((K, 4))
    act[:, 0] = _cosine_window(t, 5.0, 7.5, 1.0)
    gain = np.full((K, 4), np.nan)
    for j in (1, 2, 3):
        s = z
        zdot = np.gradient(z, t)
        gain[:, j] = 0.05 + zdot / (1 - s + 0.01)
    return SimulationResult(
        t=t, q=q, qdot=qdot, pose=pose, robot_names=names,
        task_names=task_names, task_levels=[1, 2, 3, 4],
        task_kinds=["obstacle", "variance", "adjacent_distance", "mean"],
        task_robots=[["R4"], names, names, names],
        task_error={"avoid_O1_R4": e_obs, "variance": e_var, "adjacent": e_adj, "mean": e_mean},
        activation=act, gain=gain,
        tbg_tf=[None, 12.0, 12.0, 12.0], tbg_t0=[None, 0.0, 0.0, 0.0], delta=[None, 0.01, 0.01, 0.01],
        tbg_alpha0=[None, 0.05, 0.05, 0.05],
        obstacle_names=["O1"], obstacle_position=obst, obstacle_safety=[0.3],
        step_wall_time=rng.uniform(50e-6, 150e-6, K), solve_count=np.ones(K, dtype=int),
        scenario={"name": "synthetic-hexagon"},
        geometry={"mean_target": goal_c, "formation": [{"center": goal_c, "radius": R, "n": 6}],
                  "circles": []},
    )


@pytest.fixture()
def saved(tmp_path):
    d = tmp_path / "res"
    simple_result().save(d)
    return d


# ---------------------------------------------------------------------------
# construction and summary
# ---------------------------------------------------------------------------


def test_shape_errors_name_the_field():
    r = simple_result()
    K = r.n_samples
    with pytest.raises(ShapeError, match=r"q: expected shape \(K, N, 2\)"):
        simple_result(q=np.zeros((K, 2)))
    with pytest.raises(ShapeError, match=r"activation: expected shape \(K, T\)"):
        simple_result(activation=np.ones((K, 3)))
    with pytest.raises(ShapeError, match=r"obstacle_position"):
        simple_result(obstacle_position=np.zeros((K, 2, 2)))
    with pytest.raises(ShapeError, match=r"task_error\['goal_R1'\]"):
        simple_result(task_error={"avoid_O1": np.zeros((K, 1)), "goal_R1": np.zeros(K)})
    with pytest.raises(ShapeError, match="tbg_tf"):
        simple_result(tbg_tf=[None])
    with pytest.raises(InvalidArgumentError, match="strictly increasing"):
        simple_result(t=np.zeros(K))
    with pytest.raises(InvalidArgumentError, match="within"):
        simple_result(activation=np.full((K, 2), 1.5))
    # ShapeError is a TeamstackError and a ValueError
    assert issubclass(ShapeError, TeamstackError) and issubclass(ShapeError, ValueError)


def test_arrays_are_read_only_copies():
    q = simple_result().q
    with pytest.raises(ValueError):
        q[0, 0, 0] = 1.0


def test_summary_numbers():
    s = simple_result().summary
    json.dumps(s, allow_nan=False)  # JSON-able, strict

    # velocity jump: computed by hand
    jump = s["max_velocity_jump"]
    assert jump["value"] == pytest.approx(math.hypot(SPEED, SPEED), abs=1e-12)
    assert jump["time"] == pytest.approx(T_JUMP)
    assert jump["robot"] == "R1"

    # obstacle: closest point of R1's path to (3, 1) is (2.5, 1) at t = 7 s
    o = s["obstacles"]["O1"]
    assert o["min_distance"] == pytest.approx(0.5, abs=1e-12)
    assert o["min_clearance"] == pytest.approx(0.5 - SAFETY, abs=1e-12)
    assert o["robot"] == "R1" and o["time"] == pytest.approx(7.0)

    # pair: R1 at (0, 0) and R2 at (0, 2) at t = 0
    (pair,) = s["robot_pairs"]
    assert pair["robots"] == ["R1", "R2"]
    assert pair["min_distance"] == pytest.approx(2.0, abs=1e-12)
    assert pair["time"] == pytest.approx(0.0)

    # TBG goal: residual e0·exp(−α0 T)·δ/(1+δ), reached at tf by construction
    g = s["tasks"]["goal_R1"]
    expected_residual = 5.0 * math.exp(-GOAL_ALPHA0 * (GOAL_TF - GOAL_T0)) * GOAL_DELTA / (1 + GOAL_DELTA)
    assert g["residual"] == pytest.approx(expected_residual, rel=1e-12)
    assert g["error_at_tf"] == pytest.approx(expected_residual, rel=1e-9)
    assert g["error_at_tf_over_residual"] == pytest.approx(1.0, rel=1e-9)
    assert g["error_start"] == pytest.approx(5.0)
    end_factor = math.exp(-GOAL_ALPHA0 * T_END) * GOAL_DELTA / (1 + GOAL_DELTA)
    assert g["error_end"] == pytest.approx(5.0 * end_factor, rel=1e-9)
    assert (g["level"], g["kind"], g["robots"], g["tf"], g["alpha0"]) == (2, "goal", ["R1"], GOAL_TF, GOAL_ALPHA0)

    # obstacle task: starts at the first sample after 6 s (cosine ramp is 0 at 6 s)
    a = s["tasks"]["avoid_O1"]
    assert a["t_start"] == pytest.approx(6.0 + DT)
    x, y = SPEED * T_JUMP, SPEED * (6.0 + DT - T_JUMP)
    assert a["error_start"] == pytest.approx(abs(math.hypot(x - 3.0, y - 1.0) - SAFETY), rel=1e-9)
    assert a["tf"] is None and a["error_at_tf"] is None and a["residual"] is None

    # timing: 199 steps of 100 µs and 2 of 1000 µs
    times = np.sort(np.r_[np.full(199, 100.0), 1000.0, 1000.0])
    assert s["step_wall_time_us"]["median"] == pytest.approx(100.0)
    pos = 0.99 * (times.size - 1)  # linear interpolation between order statistics
    lo = int(math.floor(pos))
    p99 = times[lo] + (pos - lo) * (times[lo + 1] - times[lo])
    assert s["step_wall_time_us"]["p99"] == pytest.approx(p99)
    assert s["simulated_time"] == pytest.approx(T_END)
    assert s["n_control_steps"] == 201
    assert (s["n_robots"], s["n_tasks"], s["n_levels"]) == (2, 2, 2)


def test_tf_outside_run_has_no_error_at_tf():
    s = simple_result(tbg_tf=[None, 50.0]).summary["tasks"]["goal_R1"]
    assert s["error_at_tf"] is None and s["residual"] is not None


# ---------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------


def _assert_same(a: SimulationResult, b: SimulationResult):
    for field in ("t", "q", "qdot", "pose", "activation", "gain", "obstacle_position", "obstacle_safety",
                  "step_wall_time", "solve_count"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.shape == y.shape, field
        np.testing.assert_array_equal(x, y, err_msg=field)
    for field in ("robot_names", "task_names", "task_levels", "task_kinds", "task_robots", "tbg_tf", "tbg_t0",
                  "delta", "tbg_alpha0", "obstacle_names", "scenario", "geometry"):
        assert getattr(a, field) == getattr(b, field), field
    assert a.task_error.keys() == b.task_error.keys()
    for k in a.task_error:
        np.testing.assert_array_equal(a.task_error[k], b.task_error[k])
    assert a.summary == b.summary


def test_save_load_round_trip(tmp_path):
    r = simple_result()
    d = r.save(tmp_path / "out", csv=True)
    assert sorted(p.name for p in d.iterdir()) == [MANIFEST, "summary.json", "trajectory.csv", "trajectory.npz"]
    back = load_result(d)
    _assert_same(r, back)
    with np.load(d / "trajectory.npz") as z:
        assert {"t", "q", "qdot", "pose", "activation", "gain", "step_wall_time", "solve_count",
                "obstacle_position", "obstacle_safety", "error__goal_R1", "error__avoid_O1", "robot_names",
                "task_names", "task_kinds", "obstacle_names"} <= set(z.files)
    doc = json.loads((d / "summary.json").read_text())
    assert doc["meta"]["task_levels"] == [1, 2]
    assert doc["meta"]["scenario"]["name"] == "simple"
    assert doc["max_velocity_jump"]["robot"] == "R1"
    lines = (d / "trajectory.csv").read_text().splitlines()
    # the positions and velocities first (the other columns: tests/test_cli_output.py)
    head = "t [s],R1_x [m],R1_y [m],R1_vx [m/s],R1_vy [m/s],R2_x [m],R2_y [m],R2_vx [m/s],R2_vy [m/s],"
    assert lines[0].startswith(head)
    assert len(lines) == 1 + r.n_samples
    row = [float(v) for v in lines[-1].split(",")[:9]]
    assert row == pytest.approx([T_END, 2.5, 2.5, 0.0, 0.5, 0.0, 2.0, 0.0, 0.0])


def test_round_trip_without_tasks_or_obstacles(tmp_path):
    K = 5
    r = SimulationResult(t=np.arange(K) * 0.1, q=np.zeros((K, 1, 2)), qdot=np.zeros((K, 1, 2)),
                         robot_names=["solo"])
    _assert_same(r, load_result(r.save(tmp_path / "r")))
    assert r.summary["step_wall_time_us"]["median"] is None


def _siblings(path: Path):
    return sorted(p.name for p in path.parent.iterdir())


def test_failed_save_leaves_nothing(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="disk full"):
        simple_result().save(tmp_path / "out")
    assert list(tmp_path.iterdir()) == []  # no result dir, no temp dir


def test_failed_save_keeps_existing_dir(tmp_path, monkeypatch):
    d = tmp_path / "out"
    simple_result().save(d)
    (d / "keep.txt").write_text("mine")
    before = {p.name: p.read_bytes() for p in d.iterdir()}

    def boom(*a, **k):
        raise RuntimeError("halfway")

    monkeypatch.setattr(json, "dump", boom)  # fails after the npz was written
    with pytest.raises(RuntimeError):
        simple_result(scenario={"name": "other"}).save(d)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    assert _siblings(d) == ["out"]


def test_interrupted_save_leaves_nothing(tmp_path, monkeypatch):
    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", interrupt)
    with pytest.raises(KeyboardInterrupt):
        simple_result().save(tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_successful_save_replaces_the_previous_result_only(tmp_path):
    d = tmp_path / "out"
    simple_result().save(d, csv=True)
    (d / "notes.txt").write_text("mine")  # the user's, added to the result directory
    simple_result(scenario={"name": "second"}).save(d)
    # the csv of the previous result is gone (teamstack wrote it), the user's file stays
    assert sorted(p.name for p in d.iterdir()) == [MANIFEST, "notes.txt", "summary.json", "trajectory.npz"]
    assert (d / "notes.txt").read_text() == "mine"
    assert load_result(d).scenario == {"name": "second"}
    assert _siblings(d) == ["out"]


def test_load_errors(tmp_path):
    from teamstack.results.store import ResultNotFoundError

    with pytest.raises(ResultNotFoundError, match="no such result directory"):
        load_result(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ResultNotFoundError, match="trajectory.npz"):
        load_result(tmp_path / "empty")


# ---------------------------------------------------------------------------
# figures and animation
# ---------------------------------------------------------------------------


def test_plots_written(tmp_path):
    from teamstack.viz.plots import PANELS, plot_result

    d = team_result().save(tmp_path / "team")
    # PNG by default; wheel speeds only for differential-drive robots (none here)
    panels = [n for n in PANELS if n != "wheels"]
    paths = plot_result(d)
    assert sorted(p.name for p in paths) == sorted(f"{n}.png" for n in panels)
    paths = plot_result(d, formats=("png", "pdf"), jobs=1)
    assert len(paths) == 2 * len(panels)
    for p in paths:
        assert p.parent == d and p.stat().st_size > 5000, p
    assert {p.name for p in paths} == {f"{n}.png" for n in panels} | {f"{n}.pdf" for n in panels}
    assert [p.name for p in d.iterdir() if p.name.startswith(".")] == [MANIFEST]  # no temp files left


def test_plots_of_object_need_out_dir(tmp_path):
    from teamstack.viz.plots import plot_result

    r = simple_result()
    with pytest.raises(InvalidArgumentError, match="out_dir"):
        plot_result(r)
    paths = plot_result(r, tmp_path / "figs", formats=["png"])
    assert all(p.suffix == ".png" and p.stat().st_size > 5000 for p in paths)
    with pytest.raises(InvalidArgumentError, match="valid formats"):
        plot_result(r, tmp_path / "figs", formats=["bmpx"])


def test_gif_written(tmp_path):
    from PIL import Image
    from PIL.GifImagePlugin import GifImageFile

    from teamstack.viz.animate import animate_result, frame_indices

    out = animate_result(team_result(), tmp_path / "a.gif", fps=10, max_frames=25)
    with Image.open(out) as im:
        assert cast(GifImageFile, im).n_frames == 25
        assert im.size == (960, 640)  # the map and the legend beside it
    # real time when possible: 10 s at 20 fps = 201 frames, capped at 300
    t = np.arange(0, 10.0001, 0.01)
    idx = frame_indices(t, 20, 300)
    assert idx.size == 201 and idx[0] == 0 and idx[-1] == t.size - 1


def test_mp4_needs_ffmpeg(tmp_path, monkeypatch):
    from teamstack.viz.animate import animate_result

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    with pytest.raises(TeamstackError, match=r"pip install .teamstack\[video\]."):
        animate_result(simple_result(), tmp_path / "a.mp4")
    with pytest.raises(InvalidArgumentError, match=r"\.gif, \.mp4"):
        animate_result(simple_result(), tmp_path / "a.avi")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------


def test_cli_plot_and_animate(saved, tmp_path, capsys):
    assert cli.main(["plot", str(saved), "--format", "png"]) == 0
    assert (saved / "overview.png").stat().st_size > 5000
    gif = tmp_path / "anim.gif"
    assert cli.main(["animate", str(saved), "--out", str(gif), "--fps", "5"]) == 0
    assert gif.stat().st_size > 0
    out = capsys.readouterr().out
    assert "wrote" in out


@pytest.mark.parametrize("command", ["plot", "animate"])
def test_cli_missing_dir(tmp_path, capsys, command):
    missing = tmp_path / "nope"
    assert cli.main([command, str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("teamstack: error:") and str(missing) in err
    assert "Traceback" not in err
    assert not missing.exists()


def test_cli_not_a_result_dir(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "teamstack: error:" in err and "trajectory.npz" in err and "Traceback" not in err


def test_cli_usage_errors(capsys):
    assert cli.main(["frobnicate"]) == 2
    assert cli.main([]) == 2
    assert cli.main(["--help"]) == 0
    assert "teamstack: error:" in capsys.readouterr().err


def test_python_dash_m(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")  # the installed package (its compiled core lives there)
    proc = subprocess.run([sys.executable, "-m", "teamstack", "plot", str(tmp_path / "missing")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("teamstack: error:") and "Traceback" not in proc.stderr


SMALL = """\
name: small
description: one robot reaches a goal past an obstacle
robots:
  - {name: R1, model: single_integrator, pose: [0.0, 0.0]}
  - {name: R2, model: single_integrator, pose: [0.0, 2.0]}
obstacles:
  - {name: O1, position: [0.5, 0.05], safety_distance: 0.15}
tasks:
  - {name: avoid, kind: obstacle, obstacle: O1, robots: R1, level: 1, gain: {type: constant, alpha: 5.0},
     trigger: {policy: early}, transition: {shape: cosine, duration: 0.2}}
  - {name: goal_R1, kind: goal, robots: R1, target: [1.0, 0.2], level: 2, gain: {type: tbg, t0: 0.0, tf: 2.0}}
  - {name: goal_R2, kind: goal, robots: R2, target: [0.5, 2.0], level: 2, gain: {type: tbg, t0: 0.0, tf: 1.5}}
simulation: {duration: 2.5, control_period: 0.01}
"""


@pytest.fixture()
def small(tmp_path):
    """A real small scenario file (2 robots, 3 tasks on 2 levels) and a spy on the
    progress callback that ``teamstack run`` hands to the real ``simulate``."""
    import teamstack

    f = tmp_path / "small.yaml"
    f.write_text(SMALL)
    seen: dict[str, list[Any]] = {"progress": []}
    real = teamstack.simulate

    def spy(scenario, *, progress=None):
        seen["progress"].append(progress)
        return real(scenario, progress=progress)

    return f, seen, spy


def test_cli_run(small, tmp_path, capsys, monkeypatch):
    import teamstack

    f, seen, spy = small
    monkeypatch.setattr(teamstack, "simulate", spy)
    out = tmp_path / "runs" / "small"
    assert cli.main(["run", str(f), "--out", str(out), "--csv"]) == 0
    assert len(seen["progress"]) == 1 and callable(seen["progress"][0])  # a progress bar unless --quiet
    assert (out / "trajectory.csv").exists() and (out / "birdseye.png").stat().st_size > 5000
    text = capsys.readouterr().out
    assert "goal_R1" in text and "goal_R2" in text and "max velocity jump" in text and "min clearance" in text
    assert re.search(r"control step: median [0-9.]+ .s", text)
    saved = load_result(out)
    again = teamstack.simulate(teamstack.load_scenario(f))  # deterministic: the same run
    np.testing.assert_array_equal(saved.t, again.t)
    np.testing.assert_array_equal(saved.q, again.q)
    np.testing.assert_array_equal(saved.qdot, again.qdot)
    assert saved.task_names == again.task_names == ["avoid", "goal_R1", "goal_R2"]
    assert saved.task_levels == [1, 2, 2]


def test_cli_run_quiet_no_plot(small, tmp_path, capsys, monkeypatch):
    import teamstack

    f, seen, spy = small
    monkeypatch.setattr(teamstack, "simulate", spy)
    out = tmp_path / "r"
    assert cli.main(["run", str(f), "--out", str(out), "--quiet", "--no-plot"]) == 0
    assert seen["progress"] == [None]  # no progress callback with --quiet
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "summary.json", "trajectory.npz"]
    assert capsys.readouterr().out == ""


def test_cli_run_bad_scenario(tmp_path, capsys):
    assert cli.main(["run", "missing", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("teamstack: error: ") and "missing" in err and "exp1" in err  # names the bundled ones
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_run_interrupted_writes_nothing(small, tmp_path, monkeypatch):
    import teamstack
    import teamstack.viz.plots

    f, _, _ = small
    real = teamstack.simulate

    def interrupted(scenario, *, progress=None):  # Ctrl-C during the run, after some progress
        def cb(fraction):
            if fraction > 0.5:
                raise KeyboardInterrupt
            return True
        return real(scenario, progress=cb)

    monkeypatch.setattr(teamstack, "simulate", interrupted)
    before = sorted(tmp_path.iterdir())
    assert cli.main(["run", str(f), "--out", str(tmp_path / "r"), "--quiet"]) == 130
    assert sorted(tmp_path.iterdir()) == before

    # interrupted while plotting: neither the result nor temp dirs remain
    monkeypatch.setattr(teamstack, "simulate", real)

    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(teamstack.viz.plots, "plot_result", interrupt)
    assert cli.main(["run", str(f), "--out", str(tmp_path / "r"), "--quiet"]) == 130
    assert sorted(tmp_path.iterdir()) == before


def test_cli_validate_and_examples(small, tmp_path, capsys):
    import teamstack

    f, _, _ = small
    assert cli.main(["validate", str(f)]) == 0
    assert capsys.readouterr().out.strip() == f"{f}: ok (2 robots, 3 tasks, 2 levels)"
    assert cli.main(["validate", str(tmp_path / "none.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli.main(["examples"]) == 0
    out = capsys.readouterr().out
    bundled = teamstack.list_scenarios()
    assert [line.split()[0] for line in out.strip().splitlines()] == [name for name, _ in bundled]
    for _name, description in bundled:
        assert " ".join(description.split())[:40] in out
