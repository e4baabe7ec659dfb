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
# runs that show what goes wrong without a mechanism (checked by their own tests)
NOT_TIMED = {"exp1/no_giving_way"}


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
        if label in NOT_TIMED:
            continue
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
    assert checked >= 20  # fig1 1, fig2 7 x 1, exp1 6, exp2 2 x 3


def test_exp1_claims(runs):
    res, summary = load(runs["exp1"])
    names = res.robot_names
    r = {n: i for i, n in enumerate(names)}
    spec = {t["name"]: t for t in res.scenario["tasks"]}
    robots = {x["name"]: x for x in res.scenario["robots"]}
    # one formation circle, as in the paper: every circle task has the same centre and radius
    circles = {(tuple(spec[n]["center"]), spec[n]["radius"]) for n in spec if spec[n]["kind"] == "circle"}
    assert len(circles) == 1
    (center, radius), = circles
    # on it at 20 s, within 2x the δ-residual of the TBG circle task (eq. 10: e = ½(ρ² − r²))
    k20 = int(np.argmin(abs(res.t - 20.0)))
    for robot in names:
        assert f"circle_{robot}" in res.task_names
        rho = np.linalg.norm(res.q[k20, r[robot]] - np.array(center))
        e0 = abs(0.5 * (np.linalg.norm(res.q[0, r[robot]] - np.array(center)) ** 2 - radius**2))
        a0, d = spec[f"circle_{robot}"]["gain"]["alpha0"], spec[f"circle_{robot}"]["gain"]["delta"]
        assert 0.5 * abs(rho**2 - radius**2) <= 2.0 * e0 * np.exp(-a0 * 20.0) * d / (1 + d), robot
    # the targets lie on that circle and are reached at 46 s (R1, R2) and 40 s (R3): within 2x the
    # δ-residual ‖q(20) − T‖·δ/(1 + δ) of the TBG goal (α0 = 0)
    targets = {t["robot"]: np.array(t["position"]) for t in summary["meta"]["geometry"]["targets"]}
    for robot, tf in (("R1", 46.0), ("R2", 46.0), ("R3", 40.0)):
        assert np.linalg.norm(targets[robot] - np.array(center)) == pytest.approx(radius, abs=1e-3)
        d = spec[f"goal_{robot}"]["gain"]["delta"]
        k = int(np.argmin(abs(res.t - tf)))
        d20 = np.linalg.norm(res.q[k20, r[robot]] - targets[robot])
        assert np.linalg.norm(res.q[k, r[robot]] - targets[robot]) <= 2.0 * d20 * d / (1 + d), robot
        # and not long before: at 0.8 of the Phase-2 window the robot is still on its way
        # (the TBG profile leaves (1 − ζ(0.8) + δ)/(1 + δ) ≈ 6.7 % of the distance at 20 s)
        k08 = int(np.argmin(abs(res.t - (20.0 + 0.8 * (tf - 20.0)))))
        assert np.linalg.norm(res.q[k08, r[robot]] - targets[robot]) > 0.03 * d20, robot
    # R1 and R2 travel in opposite directions along the circle (the signed angle swept)
    def swept(robot):
        p = res.q[k20:int(np.argmin(abs(res.t - 46.0))), r[robot]] - np.array(center)
        return float(np.sum(np.diff(np.unwrap(np.arctan2(p[:, 1], p[:, 0])))))
    assert swept("R1") * swept("R2") < 0 and min(abs(swept("R1")), abs(swept("R2"))) > np.radians(60)
    # they pass with their bodies apart: footprints (body radius + look-ahead about the controlled
    # point) at least d_s − 1 cm apart, bodies (axle centres, body radii) apart
    pair = spec["avoid_R1_R2"]
    assert pair["between"] == "bodies"
    foot = {n: robots[n]["radius"] + robots[n]["lookahead"] for n in ("R1", "R2")}
    d12 = np.linalg.norm(res.q[:, r["R1"]] - res.q[:, r["R2"]], axis=1)
    assert (d12 - foot["R1"] - foot["R2"]).min() >= pair["safety_distance"] - 0.01
    axle = np.linalg.norm(res.pose[:, r["R1"], :2] - res.pose[:, r["R2"], :2], axis=1)
    body = axle - robots["R1"]["radius"] - robots["R2"]["radius"]
    assert body.min() > 0.0
    entry = next(p for p in summary["robot_pairs"] if set(p["robots"]) == {"R1", "R2"})
    assert entry["min_body_clearance"] == pytest.approx(body.min(), abs=1e-9)
    # The pair trigger ('early' policy) acts in Phase 2 only, as the scenario defines it:
    # it cannot switch on before the goals start or before the footprints come within its
    # activation distance, it ramps in and out over the transition duration, it is on
    # through the closest approach, and it is off again before the goals' t_f.
    period = res.scenario["simulation"]["control_period"]
    a = res.activation[:, res.task_names.index("avoid_R1_R2")]
    on = res.t[a > 0]
    full = res.t[a >= 1.0 - 1e-12]
    assert on.size and full.size
    gap12 = d12 - foot["R1"] - foot["R2"]
    crossing = res.t[np.argmax(gap12 < pair["trigger"]["activation_distance"])]
    assert spec["goal_R1"]["active"]["start"] < crossing <= on[0]
    assert full[0] - on[0] == pytest.approx(pair["transition"]["duration"], abs=period + 1e-9)
    assert on[-1] - full[-1] == pytest.approx(pair["transition"]["duration"], abs=period + 1e-9)
    assert on[0] <= res.t[np.argmin(gap12)] <= on[-1] < spec["goal_R1"]["gain"]["tf"]
    # and where the paper has it: both robots' velocities vary between 30 and 40 s
    assert 30.0 < on[0] and on[-1] < 40.0
    # R2 gives way: its circle task ramps out during the pass (H3) and is fully back before 46 s (H4)
    c2 = res.activation[:, res.task_names.index("circle_R2")]
    assert c2[(res.t > on[0]) & (res.t < on[-1])].min() == 0.0
    assert np.all(c2[res.t >= on[-1] + spec["circle_R2"]["transition"]["duration"] + 0.05] == 1.0)
    # R1 meets the obstacle in Phase 1 only; every robot whose path comes near O1 has its task
    o1 = np.array(res.scenario["obstacles"][0]["position"])
    near = [n for n in names if np.min(np.linalg.norm(res.pose[:, r[n], :2] - o1, axis=1)) < 0.8]
    assert set(near) <= {n for t in res.task_names if t.startswith("avoid_O1_") for n in [t[len("avoid_O1_"):]]}
    on = res.t[res.activation[:, res.task_names.index("avoid_O1_R1")] > 0]
    assert on.size and on[-1] < 20.0
    # bodies stay out of the obstacle's safety disc (the task measures body to body)
    ds = res.obstacle_safety[0]
    for n in names:
        gap = np.linalg.norm(res.pose[:, r[n], :2] - o1, axis=1) - robots[n]["radius"] - ds
        assert gap.min() >= -0.01, n
    # camera rate
    assert abs(np.median(np.diff(res.t)) - 0.033) < 1e-9


def test_exp1_without_giving_way_stops_face_to_face(runs):
    """The variant without yield_to (goals on one level): R1 and R2 stop on the circle at the
    pair-avoidance distance and miss their targets by a large fraction of the way."""
    res, summary = load(runs["exp1"] / "no_giving_way")
    r = {n: i for i, n in enumerate(res.robot_names)}
    robots = {x["name"]: x for x in res.scenario["robots"]}
    targets = {t["robot"]: np.array(t["position"]) for t in summary["meta"]["geometry"]["targets"]}
    k20, k46 = (int(np.argmin(abs(res.t - t))) for t in (20.0, 46.0))
    for robot in ("R1", "R2"):
        d20 = np.linalg.norm(res.q[k20, r[robot]] - targets[robot])
        assert np.linalg.norm(res.q[k46, r[robot]] - targets[robot]) > 0.5 * d20, robot
    # stopped: the pair constraint holds them at its distance, both at rest on the circle
    pair = next(t for t in res.scenario["tasks"] if t["name"] == "avoid_R1_R2")
    foot = sum(robots[n]["radius"] + robots[n]["lookahead"] for n in ("R1", "R2"))
    gap = np.linalg.norm(res.q[k46:, r["R1"]] - res.q[k46:, r["R2"]], axis=1) - foot
    assert np.all(abs(gap - pair["safety_distance"]) < 0.05)
    assert np.abs(res.qdot[k46:, [r["R1"], r["R2"]]]).max() < 0.01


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
    assert {"without_obstacle", "short", "long", "paper", "paper_short", "paper_long"} <= subs
    res, summary = load(d / "without_obstacle")
    assert "avoid" not in res.task_names
    # without the task the straight path enters the safety distance: there is something to avoid
    assert summary["obstacles"]["O1"]["min_clearance"] < 0.0
    base, _ = load(d)
    # the obstacle task switches on and off once in the selected run
    a = base.activation[:, base.task_names.index("avoid")]
    assert np.count_nonzero(np.diff((a > 0).astype(int)) == 1) == 1
    assert np.count_nonzero(np.diff((a > 0).astype(int)) == -1) == 1


def _clearance(res):
    """Smallest distance of the robot to O1 minus the safety distance, from the trajectory."""
    dist = np.linalg.norm(res.q[:, 0, :] - res.obstacle_position[:, 0, :], axis=1)
    return float(dist.min() - res.obstacle_safety[0])


def test_fig2_selected_trajectory_avoids_the_obstacle(runs):
    """The caption's claim: the selected run (early trigger, 0.2 s) and the short one stay
    outside the safety distance; under the paper's policy (on only inside d_s) every run goes in,
    by at most the distance covered during its ramp."""
    d = runs["fig2"]
    for label in ("", "short"):
        res, summary = load(d / label)
        assert _clearance(res) > 0.0, label or "base"
        assert summary["obstacles"]["O1"]["min_clearance"] == pytest.approx(_clearance(res), abs=1e-9)
    for label in ("paper", "paper_short", "paper_long", "long"):
        res, _ = load(d / label)
        spec = next(t for t in res.scenario["tasks"] if t["name"] == "avoid")
        speed = np.linalg.norm(res.qdot[:, 0, :], axis=1).max()
        assert -speed * spec["transition"]["duration"] <= _clearance(res), label
        if spec["trigger"]["policy"] == "paper":
            assert _clearance(res) < 0.0, label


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
