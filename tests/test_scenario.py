"""Tests of scenario loading and validation (teamstack.scenario).

The valid files in tests/data/scenarios/ are checked value by value; every
file of the broken corpus in tests/data/broken/ must fail with a
ScenarioError naming the file, the line marked ``# <-- mistake`` and the key
listed in tests/data/broken/EXPECTED.yaml.
"""

from __future__ import annotations

import dataclasses
from typing import Any
import json
import math
import random
import re
import warnings
from pathlib import Path

import pytest
import yaml

from teamstack.errors import RobotIndexError, ScenarioError
from teamstack.scenario import (
    PRESETS,
    Scenario,
    ScenarioWarning,
    list_scenarios,
    load_scenario,
    parse_dict,
    parse_scenario,
    validate_file,
)

DATA = Path(__file__).parent / "data"
VALID = DATA / "scenarios"
BROKEN = DATA / "broken"
EXPECTED: dict[str, str] = yaml.safe_load((BROKEN / "EXPECTED.yaml").read_text(encoding="utf-8"))
BROKEN_FILES = sorted(p.name for p in BROKEN.glob("*.yaml") if p.name != "EXPECTED.yaml")
VALID_FILES = sorted(p.name for p in VALID.glob("*.yaml"))
MARK = "# <-- mistake"


def load_quiet(path: Path | str) -> Scenario:
    """Load a scenario, failing the test on any ScenarioWarning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        return load_scenario(path)


def task(scenario: Scenario, name: str):
    matches = [t for t in scenario.tasks if t.name == name]
    assert len(matches) == 1, [t.name for t in scenario.tasks]
    return matches[0]


def regular_polygon(n: int, radius: float, phase: float = 0.3) -> list[tuple[float, float]]:
    return [(radius * math.cos(phase + 2 * math.pi * k / n), radius * math.sin(phase + 2 * math.pi * k / n))
            for k in range(n)]


def all_numbers(obj) -> list:
    """Every int/float leaf of a dataclass tree (bools and names excluded)."""
    out = []
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if f.name in ("seed", "transition_cap", "level"):
                continue
            out += all_numbers(getattr(obj, f.name))
    elif isinstance(obj, (tuple, list)):
        for x in obj:
            out += all_numbers(x)
    elif isinstance(obj, dict):
        for x in obj.values():
            out += all_numbers(x)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        out.append(obj)
    return out


# --------------------------------------------------------------------------
# Valid files
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", VALID_FILES)
def test_valid_files_load(name: str) -> None:
    scenario = load_quiet(VALID / name)
    assert isinstance(scenario, Scenario)
    assert scenario.source == str(VALID / name)
    assert all(isinstance(x, float) for x in all_numbers(scenario))
    assert all(math.isfinite(x) for x in all_numbers(scenario))
    used = sorted({t.level for t in scenario.tasks})
    assert [lv.level for lv in scenario.levels] == used
    assert validate_file(VALID / name) == scenario


def test_minimal() -> None:
    s = load_quiet(VALID / "minimal.yaml")
    assert s.name == "minimal"
    assert s.description == "One Create 2 robot reaches a target in 5 s."
    (r,) = s.robots
    assert r.model == "unicycle" and r.preset == "create2"
    assert r.pose == (0.0, 0.0, 0.0)
    assert r.lookahead == 0.1
    assert (r.axle_length, r.wheel_diameter, r.max_wheel_speed) == (0.235, 0.072, 0.5)
    assert r.wheel_time_constant == 0.0
    (t,) = s.tasks
    assert (t.name, t.kind, t.robots, t.level) == ("reach", "goal", ("R1",), 1)
    assert t.params == {"target": (1.0, 0.5)}
    assert (t.gain.type, t.gain.t0, t.gain.tf, t.gain.alpha0, t.gain.delta) == ("tbg", 0.0, 5.0, 0.0, 0.01)
    assert t.gain.alpha is None
    assert t.activation.mode == "always"
    assert (t.transition.shape, t.transition.duration) == ("abrupt", 0.0)
    assert t.damping == 0.0
    assert s.obstacles == ()
    assert [(lv.level, lv.damping) for lv in s.levels] == [(1, 0.0)]
    sim = s.simulation
    assert (sim.duration, sim.dt, sim.control_period, sim.integrator, sim.seed, sim.transition_cap) == (
        6.0, 0.001, 0.01, "rk4", 0, 12)
    assert sim.control_steps == 10


def test_presets_and_overrides() -> None:
    s = load_quiet(VALID / "circle_phases.yaml")
    r1, r2, r3 = s.robots
    assert r1.axle_length == PRESETS["create1"]["axle_length"] == 0.258
    assert r1.wheel_diameter == 0.078
    assert r1.max_wheel_speed == 0.4  # explicit key overrides the preset
    assert r2.max_wheel_speed == 0.5
    assert (r2.lookahead, r2.wheel_time_constant) == (0.08, 0.05)
    assert r2.pose == (1.2, -0.5, 0.0)  # theta defaults to 0
    assert (r3.preset, r3.axle_length, r3.wheel_diameter, r3.max_wheel_speed) == (None, 0.3, None, None)
    assert r3.pose == (0.0, 1.3, -1.5708)


def test_expansion_of_local_tasks() -> None:
    s = load_quiet(VALID / "circle_phases.yaml")
    assert [t.name for t in s.tasks] == [
        "avoid", "apart", "ring_R1", "ring_R2", "ring_R3", "final_R1", "final_R2", "final_R3"]
    for rname in ("R1", "R2", "R3"):
        t = task(s, f"ring_{rname}")
        assert t.robots == (rname,)
        assert t.params == {"center": (0.0, 0.0), "radius": 0.8}
        assert t.level == 2 and t.damping == 0.02
        assert t.gain.type == "tbg" and t.gain.tf == 20.0
    assert task(s, "final_R1").params == {"target": (0.8, 0.0)}
    assert task(s, "final_R2").params == {"target": (-0.8, 0.0)}
    final_r3 = task(s, "final_R3")  # a single-robot task keeps its name
    assert final_r3.params == {"target": (0.0, 0.8)} and final_r3.gain.delta == 0.02


def test_activation_and_transitions() -> None:
    s = load_quiet(VALID / "circle_phases.yaml")
    avoid = task(s, "avoid")
    assert avoid.params == {"obstacle": "O1", "between": "bodies"}
    assert (avoid.activation.mode, avoid.activation.policy, avoid.activation.activation_distance) == (
        "trigger", "early", 0.5)
    assert (avoid.transition.shape, avoid.transition.duration) == ("cosine", 1.0)
    apart = task(s, "apart")  # exactly two robots: one task, name unchanged
    assert apart.robots == ("R1", "R2") and apart.params == {"safety_distance": 0.35, "between": "bodies"}
    assert apart.activation.policy == "paper"
    assert apart.activation.activation_distance == 0.35  # paper default: the safety distance
    assert (apart.transition.shape, apart.transition.duration) == ("quintic", 0.8)
    final = task(s, "final_R1")
    assert (final.activation.mode, final.activation.start, final.activation.end) == ("window", 20.0, None)
    assert (final.transition.shape, final.transition.duration) == ("cosine", 1.0)  # shape defaults to cosine
    assert (task(s, "final_R3").activation.start, task(s, "final_R3").activation.end) == (20.0, 50.0)
    assert task(s, "ring_R1").activation.mode == "always"


def test_levels_damping() -> None:
    s = load_quiet(VALID / "circle_phases.yaml")
    # level 1 overridden by `levels:`, level 2 is the max of its tasks' damping.
    assert [(lv.level, lv.damping) for lv in s.levels] == [(1, 0.001), (2, 0.02), (3, 0.0)]
    assert s.simulation.control_steps == 33 and s.simulation.seed == 3


def test_early_default_activation_distance() -> None:
    s = load_quiet(VALID / "formation.yaml")
    a = task(s, "avoid_walker").activation
    assert (a.mode, a.policy) == ("trigger", "early")
    assert a.activation_distance == pytest.approx(0.2 + 0.2)  # safety_distance + 0.2
    s = load_quiet(VALID / "pairs.yaml")
    assert task(s, "keep_apart_A_B").activation.activation_distance == 0.6


def test_speed_to_times() -> None:
    s = load_quiet(VALID / "formation.yaml")
    walker, cart, door, post = s.obstacles
    # (0,0) -> (3,0) -> (3,4) at 0.5 m/s: 3 m then 4 m.
    assert walker.motion == "waypoints"
    assert walker.waypoints == ((0.0, 0.0), (3.0, 0.0), (3.0, 4.0))
    assert walker.times == pytest.approx((0.0, 6.0, 14.0))
    assert walker.position_at(3.0) == pytest.approx((1.5, 0.0))
    assert walker.position_at(10.0) == pytest.approx((3.0, 2.0))
    assert walker.position_at(99.0) == pytest.approx((3.0, 4.0))
    assert walker.velocity_at(1.0) == pytest.approx((0.5, 0.0))
    assert walker.velocity_at(7.0) == pytest.approx((0.0, 0.5))
    assert walker.velocity_at(20.0) == (0.0, 0.0)
    assert (door.waypoints, door.times) == (((1.0, 1.0), (1.0, 2.0), (0.0, 2.0)), (0.0, 4.0, 9.0))
    assert door.position_at(2.0) == pytest.approx((1.0, 1.5))
    assert (cart.motion, cart.velocity, cart.waypoints, cart.times) == ("velocity", (-0.1, 0.0), None, None)
    assert cart.position_at(10.0) == pytest.approx((1.0, 2.0))
    assert (post.motion, post.velocity, post.waypoints) == ("static", None, None)
    assert post.position_at(5.0) == (1.0, 0.5)


def test_formation_radius_matches_closed_forms() -> None:
    s = load_quiet(VALID / "formation.yaml")
    spread, ring, sub_ring = task(s, "spread"), task(s, "ring"), task(s, "sub_ring")
    R = 0.5
    assert spread.robots == ("R1", "R2", "R3", "R4", "R5", "R6")  # robots: all
    assert spread.params["target"] == pytest.approx((R**2 / 2, R**2 / 2))
    assert ring.robots == spread.robots  # global kinds default to the whole team
    assert ring.params["target"] == pytest.approx(3 * R**2)  # hexagon: 2N R^2 sin^2(pi/N) = 3 R^2
    # Independent check: evaluate e(q) of docs/design.md#tasks on a regular polygon.
    value: Any
    for t, n, radius in ((spread, 6, R), (ring, 6, R), (sub_ring, 3, 0.3)):
        pts = regular_polygon(n, radius)
        if t.kind == "variance":
            mx = sum(p[0] for p in pts) / n
            my = sum(p[1] for p in pts) / n
            value = (sum((p[0] - mx) ** 2 for p in pts) / n, sum((p[1] - my) ** 2 for p in pts) / n)
            assert t.params["target"] == pytest.approx(value)
        else:
            value = 0.5 * sum((pts[i][0] - pts[i - 1][0]) ** 2 + (pts[i][1] - pts[i - 1][1]) ** 2
                              for i in range(n))
            assert t.params["target"] == pytest.approx(value)
    assert sub_ring.robots == ("R1", "R2", "R3")
    assert task(s, "sub_spread").params == {"target": (0.1, 0.05)}
    assert task(s, "explicit_ring").params == {"target": 0.27}
    assert task(s, "centroid").gain == dataclasses.replace(task(s, "centroid").gain, type="constant", alpha=2.0)


def test_pair_expansion_and_defaults() -> None:
    s = load_quiet(VALID / "pairs.yaml")
    pairs = [(t.name, t.robots) for t in s.tasks if t.kind == "pair_avoidance"]
    assert pairs == [
        ("keep_apart_A_B", ("A", "B")), ("keep_apart_A_C", ("A", "C")), ("keep_apart_A_D", ("A", "D")),
        ("keep_apart_B_C", ("B", "C")), ("keep_apart_B_D", ("B", "D")), ("keep_apart_C_D", ("C", "D")),
        # barrier form (no trigger), no ramp: one task over every pair of its robots
        ("cross", ("A", "C", "D")),
    ]
    assert task(s, "cross").barrier is not None and task(s, "cross").params["safety_distance"] == 0.25
    assert all(t.damping == 0.01 for t in s.tasks if t.name.startswith("keep_apart"))
    assert task(s, "swap_B").params == {"target": (-1.0, 0.0)}
    assert task(s, "home_C").activation == dataclasses.replace(
        task(s, "home_C").activation, mode="window", start=None, end=2.5)
    assert task(s, "swap_A").gain.type == "constant" and task(s, "swap_A").gain.alpha == 1.0
    assert all(r.model == "single_integrator" and r.lookahead == 0.0 and r.pose[2] == 0.0 for r in s.robots)
    sim = s.simulation
    assert (sim.dt, sim.control_period, sim.integrator, sim.control_steps) == (0.001, 0.001, "rk4", 1)
    assert s.description == ""


def test_robot_index_and_to_dict() -> None:
    s = load_quiet(VALID / "circle_phases.yaml")
    assert [s.robot_index(n) for n in ("R1", "R2", "R3")] == [0, 1, 2]
    with pytest.raises(RobotIndexError, match="R1"):
        s.robot_index("R7")
    d = s.to_dict()
    again = json.loads(json.dumps(d))
    assert again == d
    assert d["robots"][0]["pose"] == [-1.2, -0.6, 0.5]
    assert {k: d["tasks"][2][k] for k in ("name", "center", "radius")} == {
        "name": "ring_R1", "center": [0.0, 0.0], "radius": 0.8}
    assert d["levels"]["1"] == {"damping": 0.001}
    assert d["simulation"]["control_period"] == 0.033
    assert "source" not in d and all("motion" not in o for o in d["obstacles"])


def test_specs_are_frozen_and_hashable() -> None:
    s = load_quiet(VALID / "minimal.yaml")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.robots[0].lookahead = 0.2  # type: ignore[misc]
    assert hash(s.tasks[0]) == hash(s.tasks[0])


def test_default_name_is_file_stem(tmp_path: Path) -> None:
    text = (VALID / "minimal.yaml").read_text(encoding="utf-8").replace("name: minimal\n", "")
    path = tmp_path / "my_run.yaml"
    path.write_text(text, encoding="utf-8")
    assert load_quiet(path).name == "my_run"
    assert load_quiet(str(path)).name == "my_run"


def test_exponent_floats_and_ints() -> None:
    s = parse_scenario(
        "robots: [{name: R1, model: single_integrator, pose: [0, 1]}]\n"
        "tasks: [{name: g, kind: goal, robots: R1, target: [1, 2], level: 1}]\n"
        "simulation: {duration: 2, dt: 1e-3, control_period: 1.0e-2}\n"
    )
    assert s.simulation.dt == 0.001 and s.simulation.control_period == 0.01
    assert s.robots[0].pose == (0.0, 1.0, 0.0) and isinstance(s.robots[0].pose[0], float)
    assert s.source is None and s.name == "scenario"


def test_control_period_multiple_tolerance() -> None:
    base = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks: [{name: g, kind: goal, robots: R1, target: [1, 2], level: 1}]\n")
    # 30 Hz camera rate, 33 integration steps per tick.
    s = parse_scenario(base + f"simulation: {{duration: 2, dt: {1 / 30 / 33!r}, control_period: {1 / 30!r}}}\n")
    assert s.simulation.control_steps == 33
    s = parse_scenario(base + "simulation: {duration: 2, dt: 0.001, control_period: 0.033}\n")
    assert s.simulation.control_steps == 33


# --------------------------------------------------------------------------
# Broken corpus
# --------------------------------------------------------------------------


def marked_line(name: str) -> int:
    lines = (BROKEN / name).read_text(encoding="utf-8").splitlines()
    marked = [i + 1 for i, line in enumerate(lines) if MARK in line]
    assert len(marked) == 1, f"{name} must mark exactly one line"
    return marked[0]


def test_corpus_is_complete() -> None:
    assert len(BROKEN_FILES) >= 24
    assert sorted(EXPECTED) == BROKEN_FILES


@pytest.mark.parametrize("name", BROKEN_FILES)
def test_broken_file(name: str) -> None:
    line = marked_line(name)
    with pytest.raises(ScenarioError) as info:
        load_scenario(BROKEN / name)
    message = str(info.value)
    assert name in message
    assert EXPECTED[name] in message
    assert f"{name}:{line}:" in message
    assert info.value.line == line
    assert info.value.path is not None and info.value.path.endswith(name)


@pytest.mark.parametrize("name, line, key", [
    ("unknown_task_kind.yaml", 8, "tasks[0].kind"),
    ("tbg_tf_not_after_t0.yaml", 15, "tasks[0].gain.tf"),
    ("undefined_robot.yaml", 14, "tasks[0].robots[1]"),
    ("missing_radius.yaml", 12, "tasks[1].radius"),
    ("bad_yaml_syntax.yaml", 3, None),
    ("duplicate_yaml_key.yaml", 16, "simulation.dt"),
    ("non_increasing_times.yaml", 17, "obstacles[0].times[2]"),
    ("unknown_top_level_key.yaml", 13, "simulaton"),
])
def test_broken_file_explicit_lines(name: str, line: int, key: str | None) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(BROKEN / name)
    assert info.value.line == line
    assert info.value.key == key
    assert f"{name}:{line}: " in str(info.value)


def test_messages_say_expected_and_given() -> None:
    with pytest.raises(ScenarioError, match=r"expected a number > 0 \[m\], got -0\.5"):
        load_scenario(BROKEN / "negative_radius.yaml")
    with pytest.raises(ScenarioError, match=r"got string '10'"):
        load_scenario(BROKEN / "string_number.yaml")
    with pytest.raises(ScenarioError, match=r"got boolean true"):
        load_scenario(BROKEN / "boolean_number.yaml")
    with pytest.raises(ScenarioError, match=r"robots: R1, R2"):
        load_scenario(BROKEN / "undefined_robot.yaml")
    with pytest.raises(ScenarioError, match=r"obstacles: O1"):
        load_scenario(BROKEN / "undefined_obstacle.yaml")


@pytest.mark.parametrize("name, suggestion", [
    ("unknown_task_kind.yaml", "circle"),
    ("unknown_top_level_key.yaml", "simulation"),
    ("unknown_model.yaml", "unicycle"),
    ("unknown_transition_shape.yaml", "cosine"),
    ("unknown_policy.yaml", "early"),
    ("unknown_task_key.yaml", "gain"),
    ("unknown_gain_type.yaml", "tbg"),
    ("undefined_robot_in_pair.yaml", "bravo"),
])
def test_did_you_mean(name: str, suggestion: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(f"did you mean '{suggestion}'?")):
        load_scenario(BROKEN / name)


def test_did_you_mean_inline() -> None:
    text = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks:\n"
            "  - {name: c, kind: circle, robots: R1, center: [0, 0], raduis: 1, level: 1}\n"
            "simulation: {duration: 1}\n")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert "did you mean 'radius'?" in str(info.value)
    assert (info.value.line, info.value.key) == (3, "tasks[0].raduis")
    assert str(info.value).startswith("<string>:3: tasks[0].raduis: ")


def test_parameter_of_another_kind() -> None:
    text = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks:\n"
            "  - {name: g, kind: goal, robots: R1, target: [0, 0], radius: 1, level: 1}\n"
            "simulation: {duration: 1}\n")
    with pytest.raises(ScenarioError, match=r"not a parameter of a goal task \(goal takes: target, targets\)"):
        parse_scenario(text)


# --------------------------------------------------------------------------
# Files that are not scenarios at all
# --------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(ScenarioError, match="no such file") as info:
        load_scenario(path)
    assert info.value.path == str(path)
    with pytest.raises(ScenarioError):
        load_scenario(tmp_path)  # a directory


def test_unknown_bundled_name() -> None:
    with pytest.raises(ScenarioError, match="no bundled scenario"):
        load_scenario("surely_not_a_bundled_scenario")


@pytest.mark.parametrize("text, line", [
    ("", 1),
    ("- 1\n- 2\n", 1),
    ("a: 1\n---\nb: 2\n", 2),
    ("robots: &r [*r]\ntasks: []\nsimulation: {duration: 1}\n", 1),
    ("robots: !!python/object:os.system {}\n", 1),
    ("robots:\n  - !!float abc\n", 2),
    ("robots: {? [a, b] : 1}\n", 1),
    ("simulation: {duration: 1}\nrobots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
     "tasks: [{name: g, kind: goal, robots: R1, target: [0, 0], level: 1}]\nnotes: {a: 1}\n", 4),
    ("\tname: x\n", 1),
])
def test_not_a_scenario(text: str, line: int) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="bad.yaml")
    assert info.value.line == line
    assert str(info.value).startswith(f"bad.yaml:{line}: ")


def test_non_utf8_file(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(path)


def test_mutations_only_raise_scenario_error() -> None:
    """Random edits of valid files either load or raise ScenarioError."""
    rng = random.Random(1234)
    tokens = ["", "-1", "0", ".nan", "[]", "{}", "[1, 2, 3]", "'x'", "all", "null", "true", "1e400",
              "- a", ": :", "[", "R9", "tbg", "&a", "*a", "!!str 3", "2.5"]
    sources = [(VALID / n).read_text(encoding="utf-8") for n in VALID_FILES]
    loaded = failed = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        for _ in range(600):
            lines = rng.choice(sources).splitlines()
            i = rng.randrange(len(lines))
            op = rng.randrange(4)
            if op == 0:
                del lines[i]
            elif op == 1:
                lines.insert(i, lines[rng.randrange(len(lines))])
            elif op == 2 and ":" in lines[i]:
                head = lines[i].rsplit(":", 1)[0]
                lines[i] = f"{head}: {rng.choice(tokens)}"
            else:
                words = re.split(r"(\W+)", lines[i])
                j = rng.randrange(len(words))
                words[j] = rng.choice(tokens)
                lines[i] = "".join(words)
            try:
                parse_scenario("\n".join(lines) + "\n", source="mutant.yaml")
                loaded += 1
            except ScenarioError as exc:
                assert str(exc).startswith("mutant.yaml")
                failed += 1
    assert loaded > 0 and failed > 0


# --------------------------------------------------------------------------
# Warnings and bundled scenarios
# --------------------------------------------------------------------------


def test_tbg_too_sharp_for_control_period_warns() -> None:
    text = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks:\n"
            "  - name: g\n"
            "    kind: goal\n"
            "    robots: R1\n"
            "    target: [1, 0]\n"
            "    level: 1\n"
            "    gain: {type: tbg, t0: 0, tf: 1, delta: 0.01}\n"
            "simulation: {duration: 2, dt: 0.01, control_period: 0.1}\n")
    # (3.42 * 0.1 / 1)^3 = 0.04 > delta = 0.01
    with pytest.warns(ScenarioWarning, match=r"too coarse") as record:
        parse_scenario(text, source="sharp.yaml")
    assert "sharp.yaml:8: tasks[0].gain" in str(record[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        parse_scenario(text.replace("delta: 0.01", "delta: 0.05"))


def test_list_and_load_bundled_scenarios() -> None:
    bundled = list_scenarios()
    assert isinstance(bundled, list)
    for name, description in bundled:
        assert isinstance(name, str) and isinstance(description, str)
        scenario = load_scenario(name)
        assert scenario.source is not None and scenario.source.endswith(f"{name}.yaml")


def test_anchors_and_merge_keys() -> None:
    text = """\
robots:
  - {name: R1, model: single_integrator, pose: [0, 0]}
  - {name: R2, model: single_integrator, pose: [1, 0]}
tasks:
  - &goal
    name: g1
    kind: goal
    robots: R1
    target: [1, 1]
    level: 1
    gain: &fast {type: tbg, t0: 0, tf: 4}
  - <<: *goal
    name: g2
    robots: R2
    level: 2
  - {name: m, kind: mean, level: 3, target: [0, 0], gain: *fast}
simulation: {duration: 5}
"""
    s = parse_scenario(text)
    g1, g2, m = s.tasks
    assert (g2.name, g2.robots, g2.level, g2.params) == ("g2", ("R2",), 2, {"target": (1.0, 1.0)})
    assert g1.gain == g2.gain == m.gain and m.gain.tf == 4.0
    with pytest.raises(ScenarioError, match="duplicate key 'name'") as info:
        parse_scenario(text.replace("    name: g2\n", "    name: g2\n    name: g3\n"))
    assert info.value.line == 14


def test_docs_example_loads() -> None:
    doc = (Path(__file__).parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    example = re.findall(r"```yaml\n(.*?)```", doc, re.S)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        s = parse_scenario(example, source="example.yaml")
    assert [t.name for t in s.tasks] == ["avoid_R1", "avoid_R2", "apart", "reach_R1", "reach_R2"]
    assert task(s, "apart").activation.activation_distance == pytest.approx(0.6)


# --------------------------------------------------------------------------
# Variants
# --------------------------------------------------------------------------

VARIANT_BASE = """\
name: team
robots:
  - {name: R1, model: single_integrator, pose: [0, 0]}
  - {name: R2, model: single_integrator, pose: [0, 1]}
obstacles:
  - {name: O1, position: [1.0, 0.1], safety_distance: 0.25}
tasks:
  - name: avoid
    kind: obstacle
    obstacle: O1
    robots: all
    level: 1
    trigger: {policy: early, activation_distance: 0.5}
    transition: {shape: quintic, duration: 0.2}
  - name: reach
    kind: goal
    targets: {R1: [2, 0], R2: [2, 1]}
    level: 2
    gain: {type: tbg, t0: 0, tf: 2, delta: 0.05}
  - name: spread
    kind: variance
    level: 3
    target: [0.1, 0.1]
levels:
  3: {damping: 0.05}
simulation:
  duration: 3
  dt: 0.01
"""


def with_variants(block: str) -> Scenario:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        return parse_scenario(VARIANT_BASE + "variants:\n" + block, source="v.yaml")


def variant_error(block: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        with_variants(block)
    assert str(info.value).startswith("v.yaml:")
    return info.value


def test_variants_file() -> None:
    s = load_quiet(VALID / "variants.yaml")
    assert s.name == "variants_small"
    assert s.variant_names == ("no_avoid", "fast", "slow")
    assert [(n, d) for n, d, _ in s.variants] == [
        ("no_avoid", "without the obstacle task"), ("fast", "transition in 0.05 s"),
        ("slow", "transition in 0.5 s")]
    assert [t.name for t in s.tasks] == ["avoid", "reach"]  # the base is unchanged
    assert task(s, "avoid").transition == dataclasses.replace(task(s, "avoid").transition, duration=0.2)
    no_avoid, fast, slow = (v for _, _, v in s.variants)
    assert no_avoid.name == "variants_small/no_avoid" and no_avoid.description == "without the obstacle task"
    assert [t.name for t in no_avoid.tasks] == ["reach"]
    assert [lv.level for lv in no_avoid.levels] == [2]
    assert no_avoid.obstacles == s.obstacles  # the obstacle stays; only its task goes
    assert (task(fast, "avoid").transition.shape, task(fast, "avoid").transition.duration) == ("cosine", 0.05)
    assert task(slow, "avoid").transition.duration == 0.5
    # everything else is the base's
    for v in (fast, slow):
        assert task(v, "reach") == task(s, "reach")
        assert (v.robots, v.obstacles, v.simulation, v.levels) == (s.robots, s.obstacles, s.simulation, s.levels)
        assert dataclasses.replace(task(v, "avoid"), transition=task(s, "avoid").transition) == task(s, "avoid")
        assert v.variants == () and v.source == s.source
    assert s.variant("fast") is fast
    d = s.to_dict()
    assert "variants" not in d  # each variant is a scenario of its own
    assert parse_dict(json.loads(json.dumps(d)), source=s.source) == dataclasses.replace(s, variants=())
    assert parse_dict(fast.to_dict(), source=s.source, name=fast.name) == fast
    assert "variants=" not in repr(s)  # the variants' full trees stay out of the repr


def test_unknown_variant_name() -> None:
    s = load_quiet(VALID / "variants.yaml")
    with pytest.raises(ScenarioError, match=r"no variant 'fats'; did you mean 'fast'\? "
                                            r"\(variants: no_avoid, fast, slow\)"):
        s.variant("fats")
    with pytest.raises(ScenarioError, match="'base' is the scenario itself"):
        s.variant("base")
    with pytest.raises(ScenarioError, match="has no variants"):
        load_quiet(VALID / "minimal.yaml").variant("fast")
    assert load_quiet(VALID / "minimal.yaml").variants == ()


def test_variant_merge_semantics() -> None:
    s = with_variants("""\
  - name: changed
    description: many changes at once
    tasks:
      avoid:
        transition: {duration: 0.4}      # shape kept (quintic)
        trigger: {policy: paper}         # activation_distance kept
      reach:
        gain: {tf: 1.5}
        targets: {R1: [3, 0], R2: [3, 1]}
    simulation: {duration: 4, integrator: euler}
    obstacles:
      O1: {position: [1.5, 0.0], velocity: [0.1, 0]}
  - name: always_on
    tasks:
      avoid: {trigger: null, transition: null}   # null removes a key: defaults apply
""")
    base = s
    changed, always_on = s.variant("changed"), s.variant("always_on")
    assert changed.description == "many changes at once"
    assert always_on.description == base.description == ""
    a = task(changed, "avoid_R1")
    assert (a.transition.shape, a.transition.duration) == ("quintic", 0.4)
    assert (a.activation.policy, a.activation.activation_distance) == ("paper", 0.5)
    g = task(changed, "reach_R2")
    assert (g.gain.type, g.gain.t0, g.gain.tf, g.gain.delta) == ("tbg", 0.0, 1.5, 0.05)
    assert g.params == {"target": (3.0, 1.0)}
    assert (changed.simulation.duration, changed.simulation.integrator, changed.simulation.dt) == (4.0, "euler", 0.01)
    (o,) = changed.obstacles
    assert (o.position, o.motion, o.velocity, o.safety_distance) == ((1.5, 0.0), "velocity", (0.1, 0.0), 0.25)
    b = task(always_on, "avoid_R2")
    assert b.activation.mode == "always" and b.transition.shape == "abrupt"
    assert task(base, "avoid_R2").activation.mode == "trigger"  # the base is untouched


def test_variant_remove_tasks() -> None:
    s = with_variants("""\
  - name: one_avoid
    remove_tasks: [avoid_R2]     # an expanded name: only that task
  - name: no_spread
    remove_tasks: [spread, avoid]  # names as written: whole entries
""")
    assert [t.name for t in s.tasks] == ["avoid_R1", "avoid_R2", "reach_R1", "reach_R2", "spread"]
    assert [t.name for t in s.variant("one_avoid").tasks] == ["avoid_R1", "reach_R1", "reach_R2", "spread"]
    v = s.variant("no_spread")
    assert [t.name for t in v.tasks] == ["reach_R1", "reach_R2"]
    # the damping override of level 3 is ignored once level 3 has no task
    assert [(lv.level, lv.damping) for lv in v.levels] == [(2, 0.0)]
    assert [(lv.level, lv.damping) for lv in s.levels] == [(1, 0.0), (2, 0.0), (3, 0.05)]


@pytest.mark.parametrize("block, line, key, pieces", [
    ("  - name: a\n    remove_tasks: [avoidd]\n", 31, "variants[0].remove_tasks[0]",
     ["in variant 'a'", "unknown task 'avoidd'; did you mean 'avoid'?", "avoid_R1"]),
    ("  - name: a\n    tasks: {reech: {level: 4}}\n", 31, "variants[0].tasks.reech",
     ["unknown task 'reech'; did you mean 'reach'?", "(tasks: avoid, reach, spread)"]),
    ("  - name: a\n    tasks: {avoid_R1: {level: 4}}\n", 31, "variants[0].tasks.avoid_R1",
     ["comes from expanding a multi-robot entry", "change the entry 'avoid'"]),
    ("  - name: a\n  - name: b\n  - name: a\n", 32, "variants[2].name",
     ["duplicate variant name 'a' (first defined on line 30)"]),
    ("  - name: base\n", 30, "variants[0].name", ["'base' is reserved"]),
    ("  - name: ../up\n", 30, "variants[0].name", ["usable as a directory name", "got '../up'"]),
    ("  - name: overview.png\n", 30, "variants[0].name", ["looks like a file name"]),
    ("  - name: a\n    remove_tasks: [avoid, avoid]\n", 31, "variants[0].remove_tasks[1]", ["listed twice"]),
    ("  - name: a\n    remove_tasks: [avoid, reach, spread]\n", 31, "variants[0].remove_tasks",
     ["must keep at least one task"]),
    ("  - name: a\n    remove_tasks: [reach]\n    tasks: {reach: {level: 4}}\n", 32, "variants[0].tasks.reach",
     ["removed by this variant's remove_tasks"]),
    ("  - name: a\n    remove_tasks: [avoid_R2]\n    tasks: {avoid: {robots: R1}}\n", 31,
     "variants[0].remove_tasks[0]", ["'avoid_R2' does not exist once the variant's other changes are applied"]),
    ("  - name: a\n    obstacles: {Ob1: {position: [0, 0]}}\n", 31, "variants[0].obstacles.Ob1",
     ["unknown obstacle 'Ob1'; did you mean 'O1'? (obstacles: O1)"]),
    ("  - name: a\n    simulaton: {dt: 0.1}\n", 31, "variants[0].simulaton", ["did you mean 'simulation'?"]),
    ("  - name: a\n    simulation: {dtt: 0.1}\n", 31, "variants[0].simulation.dtt",
     ["in variant 'a': unknown key 'dtt' in simulation; did you mean 'dt'?"]),
    ("  - name: a\n    tasks:\n      reach:\n        gain: {tf: -1}\n", 33, "variants[0].tasks.reach.gain.tf",
     ["in variant 'a': expected tf > t0 = 0 s, got -1"]),
    ("  - name: a\n    tasks:\n      reach:\n        gain: {tf: null}\n", 33, "variants[0].tasks.reach.gain.tf",
     ["in variant 'a': missing required key 'tf' in a tbg gain"]),
    ("  - name: a\n    tasks: {avoid: 3}\n", 31, "variants[0].tasks.avoid", ["expected changes to task 'avoid'"]),
    ("  - name: a\n    remove_tasks: avoid\n", 31, "variants[0].remove_tasks", ["expected task names to remove"]),
    ("  - just_a_name\n", 30, "variants[0]", ["expected a variant"]),
    ("  - {description: nameless}\n", 30, "variants[0].name", ["missing required key 'name' in a variant"]),
])
def test_variant_errors(block: str, line: int, key: str, pieces: list[str]) -> None:
    err = variant_error(block)
    assert (err.line, err.key) == (line, key), str(err)
    for piece in pieces:
        assert piece in str(err)


def test_variant_error_at_a_base_key_names_the_variant() -> None:
    # The variant's dt makes the base's (valid) control period invalid: the
    # error points at the base value and says which variant it is.
    text = VARIANT_BASE.replace("  dt: 0.01\n", "  dt: 0.005\n  control_period: 0.01\n")
    text += "variants:\n  - name: ok\n  - name: coarse\n    simulation: {dt: 0.003}\n"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="v.yaml")
    err = info.value
    assert (err.line, err.key) == (29, "simulation.control_period")
    assert "in variant 'coarse' (variants[1]): expected an integer multiple of dt = 0.003 s" in str(err)
    # a kind changed by a variant: the base's own keys become wrong
    err = variant_error("  - name: k\n    tasks: {reach: {gain: {type: constant}}}\n")
    assert (err.line, err.key) == (19, "tasks[1].gain.t0")
    assert "in variant 'k' (variants[0]): 't0' is not a parameter of a constant gain" in str(err)


def test_variant_warnings_are_not_repeated() -> None:
    text = VARIANT_BASE.replace("delta: 0.05", "delta: 0.001").replace("  dt: 0.01\n",
                                                                       "  dt: 0.01\n  control_period: 0.1\n")
    text += "variants:\n  - name: same\n    simulation: {duration: 4}\n  - name: sharper\n" \
            "    tasks: {reach: {gain: {tf: 1}}}\n"
    with pytest.warns(ScenarioWarning) as record:
        parse_scenario(text, source="w.yaml")
    messages = [str(w.message) for w in record]
    assert len(messages) == 2, messages
    assert messages[0].startswith("w.yaml:19: tasks[1].gain:")
    assert messages[1].startswith("w.yaml:34: variants[1].tasks.reach.gain: in variant 'sharper': TBG gain")


def test_docs_variants_example_loads() -> None:
    doc = (Path(__file__).parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    example = [b for b in re.findall(r"```yaml\n(.*?)```", doc, re.S) if "variants:" in b][0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        s = parse_scenario(example, source="run.yaml")
    assert s.variant_names == ("no_avoid", "fast", "abrupt", "closer")
    assert [t.name for t in s.variant("no_avoid").tasks] == ["reach"]
    assert task(s.variant("abrupt"), "avoid").transition.shape == "abrupt"
    assert s.variant("closer").obstacles[0].position == (1.0, 0.02)
    # the error messages quoted in the docs
    for old, new, quoted in [
        ("remove_tasks: [avoid]", "remove_tasks: [avoidd]",
         "run.yaml:26: variants[0].remove_tasks[0]: in variant 'no_avoid': unknown task 'avoidd'; "
         "did you mean 'avoid'? (tasks: avoid, reach)"),
        ("duration: 0.05}", "duration: -0.05}",
         "run.yaml:30: variants[1].tasks.avoid.transition.duration: in variant 'fast': expected a number "
         ">= 0 [s], got -0.05"),
    ]:
        assert quoted in doc
        with pytest.raises(ScenarioError) as info:
            parse_scenario(example.replace(old, new), source="run.yaml")
        assert str(info.value) == quoted
    with pytest.raises(ScenarioError) as info:
        parse_scenario(example.replace("name: closer", "name: coarse").replace(
            "    simulation: {duration: 3.0}", "    simulation: {dt: 0.003}"), source="run.yaml")
    assert str(info.value).startswith("run.yaml:21: simulation.control_period: in variant 'coarse' (variants[3]): "
                                      "expected an integer multiple of dt = 0.003 s")
