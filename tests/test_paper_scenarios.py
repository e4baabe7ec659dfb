"""End-to-end runs of the bundled scenarios (the paper's figures and
experiments), checking the paper's claims on the saved results, and the command
line on the broken-scenario corpus."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import teamstack as ts
from teamstack.cli import main

BROKEN = Path(__file__).parent / "data" / "broken"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every bundled scenario run once through the CLI, with its figures."""
    out = {}
    root = tmp_path_factory.mktemp("paper")
    for name in ("fig1", "fig2", "exp1", "exp2"):
        d = root / name
        assert main(["run", name, "--out", str(d), "--quiet", "--format", "png"]) == 0
        out[name] = d
    return out


def load(d: Path):
    return ts.load_result(d), json.loads((d / "summary.json").read_text())


def result_dirs(runs):
    for name, d in runs.items():
        yield name, d
        for sub in sorted(p for p in d.iterdir() if p.is_dir() and (p / "summary.json").exists()):
            yield f"{name}/{sub.name}", sub


def test_bundled_scenarios_are_listed():
    names = [n for n, _ in ts.list_scenarios()]
    assert {"fig1", "fig2", "exp1", "exp2"} <= set(names)


def test_every_tbg_task_follows_its_closed_form(runs):
    """At 0.8 T the error is still well above the δ-residual; at tf it is within 2× of it."""
    checked = 0
    for label, d in result_dirs(runs):
        res, _ = load(d)
        for i, name in enumerate(res.task_names):
            if res.tbg_tf[i] is None:
                continue
            t0, tf, delta, a0 = res.tbg_t0[i], res.tbg_tf[i], res.delta[i], res.tbg_alpha0[i]
            err = np.linalg.norm(res.task_error[name], axis=1)
            k0 = int(np.argmin(abs(res.t - t0)))
            if res.activation[k0, i] == 0.0:  # a task inserted at t0 starts at its first active sample
                k0 = int(np.argmax(res.activation[:, i] > 0))
            e0 = err[k0]
            residual = e0 * np.exp(-a0 * (tf - t0)) * delta / (1 + delta)
            e_tf = err[int(np.argmin(abs(res.t - tf)))]
            e_08 = err[int(np.argmin(abs(res.t - (t0 + 0.8 * (tf - t0)))))]
            assert e_tf <= 2.0 * residual, f"{label}: {name} |e(tf)| = {e_tf:.3g} > 2 x {residual:.3g}"
            assert e_08 >= 3.0 * residual, f"{label}: {name} converged too early ({e_08:.3g} at 0.8 T)"
            checked += 1
    assert checked >= 17  # fig1 1, fig2 4 x 1, exp1 6, exp2 2 x 3


def test_exp1_claims(runs):
    res, summary = load(runs["exp1"])
    names = res.robot_names
    r = {n: i for i, n in enumerate(names)}
    # on the formation circle (each robot's lane) at its t_f = 20 s: the circle error
    # e = ½(ρ² − r²) is within 2x its δ-residual there (as for every TBG task above), so
    # |ρ − r| = 2|e|/(ρ + r) <= 4 residual/(ρ + r), the residual e(0) e^{−α0 T} δ/(1 + δ)
    k20 = int(np.argmin(abs(res.t - 20.0)))
    circles = [t for t in ts.load_scenario("exp1").tasks if t.kind == "circle"]
    assert {t.robots[0] for t in circles} == {"R1", "R2", "R3"}
    for task in circles:
        robot, radius, g = task.robots[0], task.params["radius"], task.gain
        assert g.tf == 20.0
        e0 = abs(res.task_error[task.name][0]).max()
        residual = e0 * np.exp(-g.alpha0 * (g.tf - g.t0)) * g.delta / (1 + g.delta)
        rho = np.linalg.norm(res.q[k20, r[robot]])
        assert abs(rho - radius) <= 4.0 * residual / (rho + radius), robot
    # targets reached at 46 s (R1, R2) and 40 s (R3)
    targets = {t["robot"]: np.array(t["position"]) for t in summary["meta"]["geometry"]["targets"]}
    for robot, tf in (("R1", 46.0), ("R2", 46.0), ("R3", 40.0)):
        k = int(np.argmin(abs(res.t - tf)))
        assert np.linalg.norm(res.q[k, r[robot]] - targets[robot]) < 0.03, robot
        # and not long before: at 0.8 of the Phase-2 window the robot is still on its way
        # (the TBG profile leaves (1 − ζ(0.8) + δ)/(1 + δ) ≈ 6.7 % of the distance at 20 s)
        k08 = int(np.argmin(abs(res.t - (20.0 + 0.8 * (tf - 20.0)))))
        d20 = np.linalg.norm(res.q[k20, r[robot]] - targets[robot])
        assert np.linalg.norm(res.q[k08, r[robot]] - targets[robot]) > 0.03 * d20, robot
    # R1 and R2 never closer than d_s - 1 cm, and they do meet (the avoidance acts)
    spec = {t.name: t for t in ts.load_scenario("exp1").tasks}
    pair_spec, goal_spec = spec["avoid_R1_R2"], spec["goal_R1"]
    d12 = np.linalg.norm(res.q[:, r["R1"]] - res.q[:, r["R2"]], axis=1)
    assert d12.min() >= pair_spec.params["safety_distance"] - 0.01
    # The pair trigger ('early' policy) acts in Phase 2 only, as the scenario defines it:
    # it cannot switch on before the goals start or before the robots come within its
    # activation distance, it ramps in and out over the transition duration, it is on
    # through the closest approach, and it is off again before the goals' t_f.
    period = ts.load_scenario("exp1").simulation.control_period
    a = res.activation[:, res.task_names.index("avoid_R1_R2")]
    on = res.t[a > 0]
    full = res.t[a >= 1.0 - 1e-12]
    assert on.size and full.size
    crossing = res.t[np.argmax(d12 < pair_spec.activation.activation_distance)]
    assert goal_spec.activation.start < crossing <= on[0]
    assert full[0] - on[0] == pytest.approx(pair_spec.transition.duration, abs=period + 1e-9)
    assert on[-1] - full[-1] == pytest.approx(pair_spec.transition.duration, abs=period + 1e-9)
    assert on[0] <= res.t[np.argmin(d12)] <= on[-1] < goal_spec.gain.tf
    # R1 meets the obstacle in Phase 1 and keeps its safety distance
    obst = res.task_names.index("avoid_O1")
    on = res.t[res.activation[:, obst] > 0]
    assert on.size and on[-1] < 20.0
    assert summary["obstacles"]["O1"]["min_clearance"] >= -0.01
    # camera rate
    assert abs(np.median(np.diff(res.t)) - 0.033) < 1e-9


def test_smooth_transitions_remove_the_velocity_jumps(runs):
    """The smooth variants' largest velocity jump is at least 10x smaller than the abrupt ones'."""
    _, fig1 = load(runs["fig1"])
    _, fig2 = load(runs["fig2"])
    assert fig2["max_velocity_jump"]["value"] * 10 <= fig1["max_velocity_jump"]["value"]
    _, smooth = load(runs["exp2"])
    _, abrupt = load(runs["exp2"] / "abrupt")
    assert smooth["max_velocity_jump"]["value"] * 10 <= abrupt["max_velocity_jump"]["value"]
    # and the abrupt jump happens when R4's obstacle task switches (within one control period),
    # which it does on reaching the safety distance (the paper's policy: on inside d_s)
    assert abrupt["max_velocity_jump"]["robot"] == "R4"
    scenario = ts.load_scenario("exp2")
    period = scenario.simulation.control_period
    obstacle = next(o for o in scenario.obstacles if o.name == "O1")
    res, _ = load(runs["exp2"] / "abrupt")
    a = res.activation[:, res.task_names.index("avoid_R4")]
    switches = np.nonzero(np.diff(a) != 0)[0] + 1
    assert switches.size >= 2 and a[switches[0]] == 1.0
    assert np.min(abs(res.t[switches] - abrupt["max_velocity_jump"]["time"])) <= period + 1e-9
    r4 = res.robot_names.index("R4")
    speed = np.linalg.norm(np.diff(res.q[:, r4], axis=0), axis=1).max()  # largest move per sample [m]
    distance = np.linalg.norm(res.q[switches[0], r4] - np.asarray(obstacle.position))
    assert distance <= obstacle.safety_distance + speed + 1e-9


def test_fig2_runs(runs):
    d = runs["fig2"]
    subs = {p.name for p in d.iterdir() if p.is_dir()}
    assert {"without_obstacle", "short", "long"} <= subs
    res, _ = load(d / "without_obstacle")
    assert "avoid" not in res.task_names
    base, _ = load(d)
    # the obstacle task switches on and off once in the selected run
    a = base.activation[:, base.task_names.index("avoid")]
    assert np.count_nonzero(np.diff((a > 0).astype(int)) == 1) == 1
    assert np.count_nonzero(np.diff((a > 0).astype(int)) == -1) == 1


def test_figures_are_written(runs):
    for label, d in result_dirs(runs):
        for panel in ("birdseye", "velocities", "errors", "activations", "overview"):
            png = d / f"{panel}.png"
            assert png.exists() and png.stat().st_size > 5000, f"{label}: {panel}"
    for name in ("fig2", "exp2"):
        for panel in ("compare_birdseye", "compare_velocities", "compare_errors"):
            png = runs[name] / f"{panel}.png"
            assert png.exists() and png.stat().st_size > 5000, f"{name}: {panel}"


EXPECTED = yaml.safe_load((BROKEN / "EXPECTED.yaml").read_text())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_broken_scenarios_exit_2_and_write_nothing(name, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(BROKEN / name), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert EXPECTED[name] in err
    assert name in err
    assert "Traceback" not in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_broken_corpus_is_large_enough():
    assert len(EXPECTED) >= 20
