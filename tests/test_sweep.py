"""Parameter sweeps (teamstack.sweep): the sweep block, drawing the runs, the
runner in this process and on Dask, resuming, the files, the report.

Expected values are computed here from numpy (SeedSequence, Generator),
itertools and the scenario files, not copied from the program's output.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")  # the 'sweep' extra; installed by the 'test' extra
import pyarrow.parquet as pq  # noqa: E402

import teamstack as ts  # noqa: E402
from teamstack.errors import ScenarioError  # noqa: E402
from teamstack.results import load_result  # noqa: E402
from teamstack.sweep.metrics import TIMING_COLUMNS  # noqa: E402
from teamstack.sweep.run import SweepError  # noqa: E402
from teamstack.sweep.spec import load_study, plan_runs  # noqa: E402

DATA = Path(__file__).parent / "data"
SMALL = DATA / "sweeps" / "small.yaml"
SRC = Path(ts.__file__).resolve().parent.parent


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _cli(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "teamstack", *args], capture_output=True, text=True,
                          env=_env(), timeout=120, **kw)


def _comparable(table):
    """runs.parquet without the wall-time columns (the only ones that may differ)."""
    return table.select([c for c in table.column_names if c not in TIMING_COLUMNS])


def _small_with(sweep: str, tmp_path: Path) -> Path:
    text = SMALL.read_text().split("\nsweep:")[0] + "\nsweep:\n" + sweep
    path = tmp_path / "study.yaml"
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------
# the sweep block and the runs it draws
# ---------------------------------------------------------------------------


def test_runs_drawn_from_spawned_seeds():
    """Run i's seed and random values come from SeedSequence(seed).spawn(runs)[i], in parameter order."""
    study = load_study(SMALL)
    runs = plan_runs(study)
    assert [r.run for r in runs] == list(range(24))
    children = np.random.SeedSequence(7).spawn(24)
    base_pose = np.array([0.0, 0.0])
    for i in (0, 5, 23):
        child = children[i]
        assert runs[i].seed == int(child.generate_state(1, dtype=np.uint32)[0])
        rng = np.random.Generator(np.random.PCG64(child))
        offset = np.clip(np.array([0.05, 0.05]) * rng.standard_normal(2), -0.08, 0.08)
        obstacle = rng.uniform([0.9, 0.0], [1.1, 0.2])
        assert runs[i].overrides["robots.R1.pose"] == pytest.approx(list(base_pose + offset), abs=0)
        assert runs[i].overrides["obstacles.O1.position"] == pytest.approx(list(obstacle), abs=0)
        assert runs[i].overrides["simulation.seed"] == runs[i].seed
    # drawing a prefix gives the same runs (nothing depends on how many are drawn)
    assert plan_runs(study, limit=5) == runs[:5]


def test_grid_sequence_and_bounds():
    study = load_study(SMALL)
    runs = plan_runs(study)
    tf = [r.overrides["tasks.reach.gain.tf"] for r in runs]
    delta = [r.overrides["tasks.reach.gain.delta"] for r in runs]
    assert tf == [1.5, 2.0] * 12                       # one grid parameter: cycles through its values
    assert delta == [0.01, 0.02, 0.05] * 8             # sequence: run i takes values[i % 3]
    for r in runs:
        x, y = r.overrides["obstacles.O1.position"]
        assert 0.9 <= x <= 1.1 and 0.0 <= y <= 0.2
        assert np.all(np.abs(r.overrides["robots.R1.pose"]) <= 0.08)


def test_full_factorial_and_normal_clipping(tmp_path):
    path = _small_with("""  seed: 3
  parameters:
    tasks.reach.gain.tf: {sampler: grid, values: [1.5, 2.0, 2.2]}
    tasks.reach.gain.delta: {sampler: grid, values: [0.01, 0.05]}
    simulation.control_period: {sampler: constant, value: 0.02}
""", tmp_path)
    study = load_study(path)
    assert study.n_runs == 6                              # runs default to the grid size
    combos = [(r.overrides["tasks.reach.gain.tf"], r.overrides["tasks.reach.gain.delta"]) for r in plan_runs(study)]
    assert combos == list(itertools.product([1.5, 2.0, 2.2], [0.01, 0.05]))
    assert {r.overrides["simulation.control_period"] for r in plan_runs(study)} == {0.02}

    path = _small_with("""  runs: 400
  parameters:
    tasks.reach.gain.tf: {sampler: normal, mean: 2.0, std: 0.5, low: 1.8, high: 2.3}
    tasks.reach.gain.delta: {sampler: choice, values: [0.01, 0.02], weights: [0, 1]}
""", tmp_path)
    values = np.array([r.overrides["tasks.reach.gain.tf"] for r in plan_runs(load_study(path))])
    assert values.min() == 1.8 and values.max() == 2.3      # clipped, and the clips are reached
    inside = values[(values > 1.8) & (values < 2.3)]
    # P(1.8 < X < 2.3) for N(2, 0.5): Phi(0.6) - Phi(-0.4) = 0.3812; 400 draws: 3 sigma ~ 0.073
    assert abs(inside.size / 400 - 0.3812) < 0.075
    assert {r.overrides["tasks.reach.gain.delta"] for r in plan_runs(load_study(path))} == {0.02}


@pytest.mark.parametrize("sweep, message, line", [
    ("  runs: 3\n  parameters:\n    robots.R1.pose: {sampler: perturbb, std: [0.1, 0.1]}\n",
     "unknown sampler 'perturbb'; did you mean 'perturb'?", 26),
    ("  runs: 3\n  parameters:\n    robots.R2.pose: {sampler: perturb, std: [0.1, 0.1]}\n",
     "no robot named 'R2'", 26),
    ("  runs: 3\n  parameters:\n    obstacles.O11.position: {sampler: constant, value: [1, 0]}\n",
     "did you mean 'O1'?", 26),
    ("  runs: 3\n  parameters:\n    tasks.reach.gain.tff: {sampler: constant, value: 3}\n",
     "did you mean 'tf'?", 26),
    ("  runs: 3\n  parameters:\n    robot.R1.pose: {sampler: constant, value: [0, 0]}\n",
     "did you mean 'robots'?", 26),
    ("  parameters:\n    tasks.reach.gain.tf: {sampler: uniform, low: 1, high: 3}\n",
     "runs: required with random samplers", 23),
    ("  runs: 3\n  parameters:\n    tasks.reach.gain.tf: {sampler: uniform, low: 3, high: 1}\n",
     "expected high >= low", 26),
    ("  runs: 3\n  parameters:\n    tasks.reach.gain.tf: {sampler: normal, mean: 2, sd: 1}\n",
     "unknown key 'sd' in a normal sampler; did you mean 'std'?", 26),
    ("  runs: 3\n  rnus: 4\n", "unknown key 'rnus' in a sweep; did you mean 'runs'?", 25),
    ("  runs: 0\n", "expected an integer >= 1 and <= 10000000, got 0", 24),
])
def test_bad_sweep_blocks(tmp_path, sweep, message, line):
    path = _small_with(sweep, tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_study(path)
    assert message in str(info.value)
    assert str(info.value).startswith(f"{path}:{line}: sweep")


def test_bad_sweep_block_on_the_command_line(tmp_path):
    path = _small_with("  runs: 3\n  parameters:\n    tasks.reach.gain.tff: {sampler: constant, value: 3}\n",
                       tmp_path)
    proc = _cli("sweep", str(path), "--out", str(tmp_path / "out"), "--serial")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"{path}:26: sweep.parameters.tasks.reach.gain.tff:" in proc.stderr and "did you mean 'tf'?" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_bad_study_file(tmp_path):
    """A study file's sweep block gets the same messages, at its own lines."""
    path = tmp_path / "s.yaml"
    path.write_text(f"scenario: {SMALL}\nsweep:\n  runs: 2\n  parameters:\n"
                    "    tasks.reach.gain.tf: {sampler: normal, mean: 2, std: -1}\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml:5: sweep\.parameters\.tasks\.reach\.gain\.tf\.std: "
                                            r"expected std >= 0, got -1"):
        load_study(path)
    path.write_text(f"scenario: {SMALL}\nsweep:\n  runs: 2\n  parameters:\n"
                    "    tasks.reach.gain.tf: {sampler: uniform, low: 1, high: true}\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml:5: sweep\.parameters\.tasks\.reach\.gain\.tf\.high: "
                                            r"expected a number, got"):
        load_study(path)
    path.write_text(f"scenario: {SMALL}\nsweeep: {{}}\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml:2: sweeep: unknown key 'sweeep' in a study file"):
        load_study(path)


def test_study_file_and_wildcards():
    study = load_study(DATA / "sweeps" / "study.yaml")
    assert study.scenario.name == "minimal" and study.n_runs == 6
    assert {r.overrides["simulation.control_period"] for r in plan_runs(study)} <= {0.01, 0.02}
    bundled = load_study("exp1_montecarlo")
    assert bundled.n_runs == 1000
    assert [p for p, _ in bundled.parameters] == ["robots.R1.pose", "robots.R2.pose", "robots.R3.pose",
                                                  "obstacles.O1.position"]
    exp1 = ts.load_scenario("exp1")
    for r in plan_runs(bundled, limit=20):
        for robot in exp1.robots:
            offset = np.array(r.overrides[f"robots.{robot.name}.pose"]) - np.array(robot.pose)
            assert np.all(np.abs(offset) <= np.array([0.1, 0.1, 0.2]) + 1e-12)
        offset = np.array(r.overrides["obstacles.O1.position"]) - np.array(exp1.obstacles[0].position)
        assert np.all(np.abs(offset) <= 0.05)


def test_local_overrides_equal_the_full_parse():
    """Poses, obstacle positions and seeds are applied entry by entry; the scenario is the one
    Scenario.with_overrides parses (the whole document again), and what an entry refuses gets the
    loader's own message."""
    from teamstack.scenario import parse_scenario
    from teamstack.sweep.overrides import _local_overrides, apply_overrides

    study = load_study("exp1_montecarlo")
    for spec in plan_runs(study, limit=60):
        assert set(spec.overrides) == {"robots.R1.pose", "robots.R2.pose", "robots.R3.pose",
                                       "obstacles.O1.position", "simulation.seed"}
        fast = _local_overrides(study.scenario, spec.overrides)
        assert fast is not None and fast == study.scenario.with_overrides(spec.overrides)
        assert apply_overrides(study.scenario, spec.overrides) == fast
        assert fast.robots[0].pose[:2] == tuple(spec.overrides["robots.R1.pose"][:2])
    # an obstacle on waypoints: its path starts at the new position, at the speed the file gives
    # (Scenario.to_dict writes the speed back as the speed: the times follow the new first segment)
    text = SMALL.read_text().split("\nsweep:")[0].replace(
        "{name: O1, position: [1.0, 0.08], safety_distance: 0.25}",
        "{name: O1, position: [1.0, 0.08], safety_distance: 0.25, waypoints: [[1.5, 0.5]], speed: 0.5}")
    base = parse_scenario(text, name="small")
    change = {"obstacles.O1.position": [0.9, 0.1], "robots.R1.pose": [0.01, -0.02], "simulation.seed": 11}
    fast = _local_overrides(base, change)
    assert fast is not None and fast == base.with_overrides(change)
    o = fast.obstacle("O1")
    assert o.waypoints == ((0.9, 0.1), (1.5, 0.5)) and o.speed == 0.5
    assert cast("tuple[float, ...]", o.times)[1] == pytest.approx(np.hypot(0.6, 0.4) / 0.5, rel=1e-12)
    assert cast("tuple[float, ...]", base.obstacle("O1").times)[1] == pytest.approx(np.hypot(0.5, 0.42) / 0.5,
                                                                                   rel=1e-12)
    # other paths take the full parse
    assert _local_overrides(base, {"tasks.reach.gain.tf": 1.5}) is None
    # refused values: the same error as the full parse
    for bad in ({"robots.R1.pose": [0.0, "x"]}, {"robots.R9.pose": [0.0, 0.0]}, {"simulation.seed": -1},
                {"obstacles.O1.position": [1.0]}, {"robots.R1.pose": None}):
        assert _local_overrides(base, bad) is None
        with pytest.raises(ScenarioError) as full:
            base.with_overrides(bad)
        with pytest.raises(ScenarioError) as ours:
            apply_overrides(base, bad)
        assert str(ours.value) == str(full.value)


def test_summary_is_a_fresh_copy_each_time():
    study = load_study(SMALL)
    result = ts.simulate(study.scenario)
    first = result.summary
    expected = json.loads(json.dumps(first))
    assert first == expected  # plain JSON: lists, not tuples
    first["tasks"]["reach"]["level"] = 99
    first["obstacles"].clear()
    again = result.summary
    assert again == expected and again is not first


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------


def test_serial_sweep_rows_parameters_and_metrics(tmp_path):
    """Each row holds the run's values, and the simulation really ran with them."""
    study = load_study(SMALL)
    out = ts.sweep(study, tmp_path / "s", serial=True, batch_size=5, save_trajectories=True, progress=False)  # type: ignore[operator]
    assert out.complete and out.done == 24 and out.failed == 0
    table = pq.read_table(tmp_path / "s" / "runs.parquet")
    assert table.column("run").to_pylist() == list(range(24))
    runs = plan_runs(study)
    doc = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert doc["runs"] == 24 and doc["base_seed"] == 7 and doc["status"]["complete"]
    assert doc["parameter_columns"] == ["robots.R1.pose[0]", "robots.R1.pose[1]", "obstacles.O1.position[0]",
                                        "obstacles.O1.position[1]", "tasks.reach.gain.tf", "tasks.reach.gain.delta"]
    assert doc["versions"]["dask"] and doc["versions"]["pyarrow"]
    rows = table.to_pylist()
    for i in (0, 7, 23):
        row, spec = rows[i], runs[i]
        assert row["seed"] == spec.seed and row["status"] == "ok"
        assert [row["robots.R1.pose[0]"], row["robots.R1.pose[1]"]] == spec.overrides["robots.R1.pose"]
        saved = load_result(tmp_path / "s" / "trajectories" / f"run-{i:07d}")
        # the robot started at the sampled pose, the obstacle sat at the sampled position
        assert saved.q[0, 0] == pytest.approx(spec.overrides["robots.R1.pose"], abs=1e-9)
        assert saved.obstacle_position[0, 0] == pytest.approx(spec.overrides["obstacles.O1.position"], abs=1e-12)
        assert saved.tbg_tf[saved.task_names.index("reach")] == spec.overrides["tasks.reach.gain.tf"]
        s = saved.summary["tasks"]["reach"]
        assert row["task.reach.error_at_tf"] == s["error_at_tf"]
        assert row["task.reach.ratio_to_residual"] == s["error_at_tf_over_residual"]
        # δ-residual from its closed form e(t0)·δ/(1+δ) (alpha0 = 0), with e(t0) = |target - start|
        e0 = np.linalg.norm(np.array([2.0, 0.0]) - saved.q[0, 0])
        d = spec.overrides["tasks.reach.gain.delta"]
        assert row["task.reach.residual"] == pytest.approx(e0 * d / (1 + d), rel=1e-9)
        clearance = np.min(np.linalg.norm(saved.q[:, 0] - saved.obstacle_position[:, 0], axis=1)) - 0.25
        assert row["obstacle.O1.min_clearance"] == pytest.approx(clearance, abs=1e-12)
        assert row["success.arrived"] == (row["task.reach.ratio_to_residual"] <= 2.0)
        assert row["success"] == (row["success.arrived"] and row["success.clear"])


def test_failed_runs_are_recorded_and_the_sweep_goes_on(tmp_path):
    path = _small_with("""  parameters:
    tasks.reach.gain.tf: {sampler: sequence, values: [2.0, -1.0, 1.5]}
""", tmp_path)
    out = ts.sweep(path, tmp_path / "s", serial=True, progress=False)  # type: ignore[operator]
    assert out.done == 3 and out.failed == 1
    rows = pq.read_table(tmp_path / "s" / "runs.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert rows[1]["error"].startswith("run 1 (") and "tasks.reach.gain.tf = -1.0" in rows[1]["error"]
    assert rows[1]["task.reach.error_at_tf"] is None and rows[2]["task.reach.error_at_tf"] > 0
    # a failed run is a finished run: a rerun has nothing left to do
    again = ts.sweep(path, tmp_path / "s", serial=True, progress=False)  # type: ignore[operator]
    assert again.new == 0 and again.done == 3


def test_output_directory_is_never_taken_over(tmp_path):
    user = tmp_path / "mine"
    user.mkdir()
    (user / "thesis.tex").write_text("precious")
    proc = _cli("sweep", str(SMALL), "--out", str(user), "--serial", "--quiet")
    assert proc.returncode == 2 and "not empty" in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in user.iterdir()) == ["thesis.tex"]
    assert (user / "thesis.tex").read_text() == "precious"
    # a sweep directory of another study is refused, and left as it was
    ts.sweep(_small_with("  parameters:\n    tasks.reach.gain.tf: {sampler: grid, values: [2.0]}\n", tmp_path),  # type: ignore[operator]
             tmp_path / "other", serial=True, progress=False)
    before = (tmp_path / "other" / "runs.parquet").read_bytes()
    with pytest.raises(SweepError, match="holds another sweep"):
        ts.sweep(SMALL, tmp_path / "other", serial=True, progress=False)  # type: ignore[operator]
    assert (tmp_path / "other" / "runs.parquet").read_bytes() == before


def test_interrupted_sweep_resumes_without_losses_or_duplicates(tmp_path):
    """Ctrl-C during a sweep, then the same command again: every run once, as in one go."""
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "teamstack", "sweep", "exp1_montecarlo", "--out", str(out), "--serial",
           "--batch-size", "2", "--quiet"]
    # exp1_montecarlo has 1,000 runs; use the first 30 of them through a study file of the same sweep
    study = tmp_path / "mc30.yaml"
    text = (SRC / "teamstack" / "sweep" / "bundled" / "exp1_montecarlo.yaml").read_text()
    study.write_text(text.replace("runs: 1000", "runs: 30"))
    cmd[4] = str(study)
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list((out / "parts").glob("part-*.parquet")):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "rerun the same command" in err
    first = pq.read_table(out / "runs.parquet").column("run").to_pylist()
    assert 0 < len(first) < 30 and first == sorted(set(first))
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{30 - len(first)} run now" in done.stdout
    table = pq.read_table(out / "runs.parquet")
    assert table.column("run").to_pylist() == list(range(30))
    reference = ts.sweep(load_study(study), tmp_path / "ref", serial=True, progress=False).table()  # type: ignore[operator]
    assert _comparable(table).equals(_comparable(reference))


@pytest.fixture(scope="module")
def reference_small(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    return ts.sweep(load_study(SMALL), d / "serial", serial=True, progress=False).table()  # type: ignore[operator]


def test_local_cluster_1_and_2_workers_identical_to_serial(tmp_path, reference_small):
    pytest.importorskip("distributed")
    study = load_study(SMALL)
    one = ts.sweep(study, tmp_path / "w1", workers=1, batch_size=4, progress=False)  # type: ignore[operator]
    two = ts.sweep(study, tmp_path / "w2", workers=2, batch_size=3, progress=False)  # type: ignore[operator]
    assert one.workers == 1 and two.workers == 2
    for out in (one, two):
        assert _comparable(out.table()).equals(_comparable(reference_small))
        # the embedded cluster's start, the wait for it, its stop and the wait for that, timed
        tm = out.timings
        assert set(tm) == {"cluster_start", "cluster_wait", "cluster_stop", "cluster_stop_wait"}
        # (the wait ends when the starting thread has exited, a scheduling delay after it took
        # its own time, so the wait may exceed the start by that much on a loaded machine)
        assert all(v >= 0 for v in tm.values()) and tm["cluster_wait"] <= tm["cluster_start"] + 0.05
        assert tm["cluster_stop_wait"] <= tm["cluster_stop"] + 0.05
        assert out.wall_time >= tm["cluster_wait"] + tm["cluster_stop_wait"]
        # the worker processes' CPU time covers at least their runs' own
        cpu = out.table().column("cpu_time_s").to_pylist()
        wall = out.table().column("wall_time_s").to_pylist()
        assert all(0 < c <= w + 1e-3 for c, w in zip(cpu, wall))
        assert out.worker_cpu_time >= sum(cpu)
    serial = ts.sweep(study, tmp_path / "s", serial=True, progress=False)  # type: ignore[operator]
    assert serial.timings == {} and serial.worker_cpu_time is None


def test_local_cluster_started_both_ways_identical_to_serial(tmp_path, reference_small, monkeypatch):
    """teamstack sweep in a fresh process forks its workers; where it cannot (here: forced), Dask's
    nannies start them. Both give the serial results and stop every worker."""
    pytest.importorskip("distributed")
    proc = _cli("sweep", str(SMALL), "--out", str(tmp_path / "fork"), "--workers", "2", "--batch-size", "3",
                "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "24/24 runs (0 failed)" in proc.stdout and "Traceback" not in proc.stderr
    doc = json.loads((tmp_path / "fork" / "sweep.json").read_text())
    assert doc["status"]["last_worker_start"] == "fork" and doc["status"]["last_workers"] == 2
    assert _comparable(pq.read_table(tmp_path / "fork" / "runs.parquet")).equals(_comparable(reference_small))

    import teamstack.sweep.run as run

    monkeypatch.setattr(run, "_fork_workers", lambda n: None)
    out = ts.sweep(load_study(SMALL), tmp_path / "nanny", workers=2, batch_size=5, progress=False)  # type: ignore[operator]
    assert out.worker_start == "nanny" and out.workers == 2
    assert _comparable(out.table()).equals(_comparable(reference_small))


def test_external_cluster_killed_worker_and_lost_scheduler(tmp_path):
    """A real scheduler and two workers (separate processes on 127.0.0.1); one worker is
    killed while the sweep runs; the sweep completes with exactly the serial results.
    Then the scheduler is killed during a second sweep, which is resumed without it."""
    pytest.importorskip("distributed")
    study = tmp_path / "mc40.yaml"
    text = (SRC / "teamstack" / "sweep" / "bundled" / "exp1_montecarlo.yaml").read_text()
    study.write_text(text.replace("runs: 1000", "runs: 40"))
    sched_file = tmp_path / "scheduler.json"
    env = _env()
    procs: list[subprocess.Popen[Any]] = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                                       "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                                      env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.time() + 30
        while time.time() < deadline and not sched_file.exists():
            time.sleep(0.05)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                                     "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                                    env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                   for _ in range(2)]
        procs += workers
        from distributed import Client
        with Client(address, timeout="20s") as c:
            c.wait_for_workers(2, timeout=30)
        out = tmp_path / "s"
        sweep = subprocess.Popen([sys.executable, "-m", "teamstack", "sweep", str(study), "--out", str(out),
                                  "--scheduler", address, "--batch-size", "1", "--quiet"],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(sweep)
        deadline = time.time() + 60
        while time.time() < deadline and len(list((out / "parts").glob("part-*.parquet"))) < 2:
            time.sleep(0.01)
        parts_at_kill = len(list((out / "parts").glob("part-*.parquet")))
        workers[0].kill()
        workers[0].wait(timeout=10)
        assert sweep.poll() is None and parts_at_kill < 40  # killed midway
        stdout, stderr = sweep.communicate(timeout=120)
        assert sweep.returncode == 0, stderr
        assert "40/40 runs (0 failed)" in stdout
        table = pq.read_table(out / "runs.parquet")
        assert table.column("run").to_pylist() == list(range(40))

        # then the whole cluster is lost midway through another sweep: exit 2, the finished
        # runs are kept, and the same study resumed (here in this process) completes
        lost = tmp_path / "lost"
        sweep = subprocess.Popen([sys.executable, "-m", "teamstack", "sweep", str(study), "--out", str(lost),
                                  "--scheduler", address, "--batch-size", "1", "--quiet"],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(sweep)
        deadline = time.time() + 60
        while time.time() < deadline and not list((lost / "parts").glob("part-*.parquet")):
            time.sleep(0.01)
        procs[0].kill()
        _, stderr = sweep.communicate(timeout=120)
        assert sweep.returncode == 2 and "lost the Dask cluster" in stderr and "rerun the same command" in stderr
        kept = pq.read_table(lost / "runs.parquet").column("run").to_pylist()
        assert 0 < len(kept) < 40
        resumed = ts.sweep(load_study(study), lost, serial=True, progress=False)  # type: ignore[operator]
        assert resumed.new == 40 - len(kept) and resumed.done == 40
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    reference = ts.sweep(load_study(study), tmp_path / "ref", serial=True, progress=False).table()  # type: ignore[operator]
    assert _comparable(table).equals(_comparable(reference))
    assert _comparable(resumed.table()).equals(_comparable(reference))


# ---------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------


def test_report_table_and_figures(tmp_path, reference_small):
    d = tmp_path / "s"
    ts.sweep(load_study(SMALL), d, serial=True, progress=False)  # type: ignore[operator]
    proc = _cli("sweep-report", str(d))
    assert proc.returncode == 0, proc.stderr
    rows = pq.read_table(d / "runs.parquet").to_pylist()
    n_success = sum(r["success"] for r in rows)
    assert f"success          {n_success}/24 ok runs" in proc.stdout
    ratios = np.array([r["task.reach.ratio_to_residual"] for r in rows])
    line = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith("task.reach.ratio_to_residual"))
    assert line.split()[1:] == ["24", f"{ratios.min():.4g}", f"{np.median(ratios):.4g}",
                                f"{np.percentile(ratios, 95):.4g}", f"{ratios.max():.4g}"]
    for name in ("distributions.png", "success_vs_parameters.png"):
        assert (d / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    missing = _cli("sweep-report", str(tmp_path / "nope"))
    assert missing.returncode == 2 and "no such directory" in missing.stderr


def test_guided_batches_cover_every_run_once_and_shrink():
    from teamstack.sweep.run import MAX_BATCH, _batches

    for n, workers in ((1000, 2), (1000, 1), (37, 2), (5, 4), (1, 3)):
        todo: list[Any] = list(range(n))  # run numbers stand for the runs: _batches only slices
        batches = _batches(todo, workers, None)
        assert [r for b in batches for r in b] == todo
        sizes = [len(b) for b in batches[:-1]]
        assert all(1 <= s <= MAX_BATCH for s in sizes) and sizes == sorted(sizes, reverse=True)
    # 1,000 runs on 2 workers: full batches first, then shrinking ones, the last ones small
    sizes = [len(b) for b in _batches(list(range(1000)), 2, None)]  # type: ignore[arg-type]
    assert sizes[0] == MAX_BATCH and max(sizes[-4:]) <= 20
    assert [len(b) for b in _batches(list(range(10)), 2, 4)] == [4, 4, 2]  # type: ignore[arg-type]


def test_local_cluster_workers_run_without_the_dask_profiler():
    distributed = pytest.importorskip("distributed")
    from teamstack.sweep.run import local_cluster

    with local_cluster(1) as cluster, distributed.Client(cluster) as client:
        import dask

        (enabled,) = client.run(lambda: dask.config.get("distributed.worker.profile.enabled")).values()
        (callbacks,) = client.run(lambda dask_worker: sorted(dask_worker.periodic_callbacks)).values()
        # the rest of the user's dask configuration reaches the workers too
        (saturation,) = client.run(lambda: dask.config.get("distributed.scheduler.worker-saturation")).values()
        (tick,) = client.run(lambda dask_worker: dask_worker.periodic_callbacks["tick"].callback_time).values()
        # the worker imported what a batch needs while it started (the preload hook), before any task
        (warm,) = client.run(lambda: {"teamstack.sweep.metrics", "teamstack.sweep.overrides",
                                      "numpy.ma"} <= set(sys.modules)).values()
    assert warm
    assert enabled is False and "profile-cycle" not in callbacks
    assert saturation == dask.config.get("distributed.scheduler.worker-saturation")
    assert tick == 1000  # ms: the event-loop tick of the workers, 20 ms by default
    assert dask.config.get("distributed.admin.tick.interval") == "20ms"  # this process's own config is unchanged
