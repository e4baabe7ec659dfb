"""What the command-line tool prints and writes: warnings at the scenario key
(through the real ``python -m teamstack`` process) and ``trajectory.csv``
read back and checked against ``trajectory.npz`` and closed forms."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import cast

import numpy as np
import pytest

import teamstack
from teamstack import cli
from teamstack.cli.main import warning_text

# the directory the teamstack under test is imported from (the checkout's src/ or site-packages)
SRC = Path(teamstack.__file__).resolve().parent.parent

SHARP = """\
name: sharp
robots: [{name: R1, model: single_integrator, pose: [0, 0]}]
tasks:
  - name: g
    kind: goal
    robots: R1
    target: [1, 0]
    level: 1
    gain: {type: tbg, t0: 0, tf: 1, delta: 0.01}
simulation: {duration: 2, dt: 0.01, control_period: 0.1}
"""
GAIN_LINE = next(n for n, text in enumerate(SHARP.splitlines(), 1) if text.strip().startswith("gain:"))


def _teamstack(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(SRC))
    return subprocess.run([sys.executable, "-m", "teamstack", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=300)


@pytest.mark.parametrize("command", ["validate", "run"])
def test_scenario_warning_names_the_file_and_line_of_the_key(tmp_path, command):
    path = tmp_path / "sharp.yaml"
    path.write_text(SHARP, encoding="utf-8")
    args = [command, str(path)] + (["--out", str(tmp_path / "out"), "--no-plot", "--quiet"] if command == "run" else [])
    proc = _teamstack(*args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # one warning, one line: no source line of teamstack under it
    assert lines[0].startswith(f"{path}:{GAIN_LINE}: warning: tasks[0].gain: TBG gain with tf - t0 = 1 s"), lines[0]
    assert "too coarse" in lines[0]
    for internal in ("ScenarioWarning", ".py:", "warnings.warn", "load_scenario("):
        assert internal not in proc.stderr


def test_scenario_warning_carries_its_location():
    with pytest.warns(teamstack.ScenarioWarning) as record:
        teamstack.scenario.parse_scenario(SHARP, source="here.yaml")
    w = cast(teamstack.ScenarioWarning, record[0].message)
    assert (w.path, w.line, w.key) == ("here.yaml", GAIN_LINE, "tasks[0].gain")
    assert str(w) == f"here.yaml:{GAIN_LINE}: tasks[0].gain: {w.message}"
    assert warning_text(w, type(w)) == f"here.yaml:{GAIN_LINE}: warning: tasks[0].gain: {w.message}"
    # other warnings: the tool's name, the category unless it is a plain UserWarning
    assert warning_text(RuntimeWarning("overflow"), RuntimeWarning) == "teamstack: warning: RuntimeWarning: overflow"
    assert warning_text(UserWarning("careful"), UserWarning) == "teamstack: warning: careful"


# ----------------------------------------------------------------------------
# trajectory.csv
# ----------------------------------------------------------------------------

DIFF_DRIVE = """\
name: csvcheck
robots:
  - {name: U1, model: unicycle, pose: [0.0, 0.0, 0.4], lookahead: 0.1, axle_length: 0.25, wheel_diameter: 0.07,
     max_wheel_speed: 0.3}
  - {name: S1, model: single_integrator, pose: [0.0, 1.0]}
obstacles:
  - {name: O1, position: [0.6, 0.1], safety_distance: 0.2}
tasks:
  - {name: avoid, kind: obstacle, obstacle: O1, robots: U1, level: 1, gain: {type: constant, alpha: 3.0},
     trigger: {policy: early, activation_distance: 0.4}, transition: {shape: cosine, duration: 0.3}}
  - {name: goal_U1, kind: goal, robots: U1, target: [1.2, 0.3], level: 2, gain: {type: tbg, t0: 0.5, tf: 3.0}}
  - {name: goal_S1, kind: goal, robots: S1, target: [0.8, 1.4], level: 2, gain: {type: constant, alpha: 2.0}}
simulation: {duration: 4.0, control_period: 0.02}
"""


@pytest.fixture(scope="module")
def csv_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("csv")
    (d / "s.yaml").write_text(DIFF_DRIVE, encoding="utf-8")
    assert cli.main(["run", str(d / "s.yaml"), "--out", str(d / "out"), "--csv", "--no-plot", "--quiet"]) == 0
    with open(d / "out" / "trajectory.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    values = np.array([[float(x) if x != "" else math.nan for x in row] for row in rows[1:]])
    return header, values, np.load(d / "out" / "trajectory.npz")


def test_csv_header_names_every_column_with_its_unit(csv_run):
    header, values, _ = csv_run
    expected = (["t [s]"]
                + ["U1_x [m]", "U1_y [m]", "U1_vx [m/s]", "U1_vy [m/s]", "U1_axle_x [m]", "U1_axle_y [m]",
                   "U1_theta [rad]", "U1_wheel_right [m/s]", "U1_wheel_left [m/s]"]
                + ["S1_x [m]", "S1_y [m]", "S1_vx [m/s]", "S1_vy [m/s]"]  # no wheels, no heading
                + ["avoid_a [1]", "avoid_alpha [1/s]", "avoid_e [m]"]
                + ["goal_U1_a [1]", "goal_U1_alpha [1/s]", "goal_U1_e1 [m]", "goal_U1_e2 [m]"]
                + ["goal_S1_a [1]", "goal_S1_alpha [1/s]", "goal_S1_e1 [m]", "goal_S1_e2 [m]"]
                + ["O1_x [m]", "O1_y [m]"])
    assert header == expected
    assert values.shape[1] == len(expected)


def test_csv_values_are_the_saved_arrays(csv_run):
    header, values, z = csv_run
    col = {name.split(" [")[0]: values[:, k] for k, name in enumerate(header)}
    K = len(z["t"])
    assert values.shape[0] == K
    rtol = 1e-9  # 10 significant digits

    def same(a, b):
        np.testing.assert_allclose(a, b, rtol=rtol, atol=1e-12)

    same(col["t"], z["t"])
    for j, r in enumerate(["U1", "S1"]):
        same(col[f"{r}_x"], z["q"][:, j, 0])
        same(col[f"{r}_vy"], z["qdot"][:, j, 1])
    same(col["U1_theta"], z["pose"][:, 0, 2])
    for i, task in enumerate(["avoid", "goal_U1", "goal_S1"]):
        same(col[f"{task}_a"], z["activation"][:, i])
    same(col["goal_U1_e1"], z["error__goal_U1"][:, 0])
    same(col["goal_S1_e2"], z["error__goal_S1"][:, 1])
    same(col["O1_y"], z["obstacle_position"][:, 0, 1])
    # the tasks did something: the avoidance switched on and off, goals reached
    assert col["avoid_a"].max() == 1.0 and col["avoid_a"][0] == 0.0
    assert abs(col["goal_S1_e1"][-1]) < 1e-2 < abs(col["goal_S1_e1"][0])


def test_csv_distance_task_is_signed_distance_minus_safety(csv_run):
    header, values, z = csv_run
    col = {name.split(" [")[0]: values[:, k] for k, name in enumerate(header)}
    # e = |q - o| - r - d_s from the positions, independent of the task's own output; r = radius + lookahead
    # = 0 + 0.1 is the unicycle's footprint about its controlled point (docs/scenarios.md, Footprints)
    d = np.hypot(col["U1_x"] - col["O1_x"], col["U1_y"] - col["O1_y"]) - 0.1 - 0.2
    np.testing.assert_allclose(col["avoid_e"], d, atol=1e-8)
    # goal error from the target, e = q - target (either sign convention as long as |e| matches)
    np.testing.assert_allclose(np.hypot(col["goal_U1_e1"], col["goal_U1_e2"]),
                               np.hypot(col["U1_x"] - 1.2, col["U1_y"] - 0.3), atol=1e-8)


def test_csv_wheel_speeds_are_the_linearization_within_the_limit(csv_run):
    header, values, _ = csv_run
    col = {name.split(" [")[0]: values[:, k] for k, name in enumerate(header)}
    b, L, limit = 0.1, 0.25, 0.3
    th = col["U1_theta"]
    # the controlled point is b ahead of the axle centre
    np.testing.assert_allclose(col["U1_x"], col["U1_axle_x"] + b * np.cos(th), atol=1e-8)
    np.testing.assert_allclose(col["U1_y"], col["U1_axle_y"] + b * np.sin(th), atol=1e-8)
    ux, uy = col["U1_vx"], col["U1_vy"]
    v = np.cos(th) * ux + np.sin(th) * uy
    w = (-np.sin(th) * ux + np.cos(th) * uy) / b
    vr, vl = v + 0.5 * L * w, v - 0.5 * L * w
    peak = np.maximum(np.abs(vr), np.abs(vl))
    scale = np.where(peak > limit, limit / np.maximum(peak, 1e-300), 1.0)  # one factor: curvature kept
    np.testing.assert_allclose(col["U1_wheel_right"], vr * scale, atol=1e-8)
    np.testing.assert_allclose(col["U1_wheel_left"], vl * scale, atol=1e-8)
    assert np.all(np.maximum(np.abs(col["U1_wheel_right"]), np.abs(col["U1_wheel_left"])) <= limit + 1e-9)
    assert np.any(peak > 1.05 * limit)  # the limit acted in this run (the scaling is tested)


def test_help_points_to_the_video_extra(capsys):
    from teamstack.viz.animate import VIDEO_EXTRA

    assert cli.main(["--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert f"pip install '{VIDEO_EXTRA}'" in out


def test_csv_of_a_result_with_unmeasured_samples_leaves_those_fields_empty(tmp_path):
    """A lab run's missing detections (NaN pose, NaN command) give empty fields, not an error."""
    from teamstack.results import load_result
    from teamstack.results.table import write_csv

    d = tmp_path / "run"
    teamstack.simulate(teamstack.scenario.parse_scenario(DIFF_DRIVE, source="s.yaml")).save(d)
    z = dict(np.load(d / "trajectory.npz"))
    z["pose"][3, 0, :] = np.nan
    z["qdot"][5, 0, :] = np.nan
    np.savez(d / "trajectory.npz", **z)
    write_csv(load_result(d), tmp_path / "t.csv")
    with open(tmp_path / "t.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == 1 + len(z["t"])
    for name in ("U1_wheel_right [m/s]", "U1_theta [rad]"):
        col = rows[0].index(name)
        assert rows[1 + 3][col] == "" and rows[1 + 4][col] != ""
    col = rows[0].index("U1_wheel_left [m/s]")
    assert rows[1 + 5][col] == "" and float(rows[1 + 6][col]) == float(rows[1 + 6][col])
