"""The schema-driven scenario format: JSON Schema, round trips, overrides, load-time limits.

The JSON Schema written by ``teamstack schema`` is checked with a generic
validator (the ``jsonschema`` package) on every bundled and test scenario, and
must reject broken ones. ``Scenario.to_dict()`` must parse back to an equal
scenario and ``with_overrides`` must give the scenario a file with the same
change would give. The load-time limits (issue 10) are checked through the
CLI: exit 2 with ``file:line``.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

import teamstack
from teamstack import _core
from teamstack import cli
from teamstack.errors import ScenarioError
from teamstack.scenario import ScenarioWarning, load_scenario, parse_dict, parse_scenario
from teamstack.scenario import facts

DATA = Path(__file__).parent / "data"
BUNDLED = sorted((Path(teamstack.__file__).parent / "scenario" / "bundled").glob("*.yaml"))
VALID = sorted((DATA / "scenarios").glob("*.yaml"))
BROKEN = DATA / "broken"


def jsonable(obj):
    """YAML data as an editor sees it in JSON: mapping keys are strings."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [jsonable(x) for x in obj]
    return obj


@pytest.fixture(scope="module")
def schema(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("schema") / "scenario.schema.json"
    assert cli.main(["schema", "--out", str(out)]) == 0
    doc = json.loads(out.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(doc)
    return doc


@pytest.mark.parametrize("path", BUNDLED + VALID, ids=lambda p: p.name)
def test_every_scenario_validates_against_the_json_schema(schema: dict, path: Path) -> None:
    data = jsonable(yaml.safe_load(path.read_text(encoding="utf-8").replace("1e-", "1.0e-")))
    jsonschema.validate(data, schema, cls=jsonschema.Draft202012Validator)


@pytest.mark.parametrize("change, reason", [
    (lambda d: d["tasks"][0].update(raduis=1.0), "unknown key"),
    (lambda d: d["tasks"][0].update(level=0), "level below 1"),
    (lambda d: d["tasks"][0].update(kind="circel"), "unknown kind"),
    (lambda d: d["simulation"].update(duration=-1.0), "negative duration"),
    (lambda d: d["simulation"].update(transition_cap=facts.MAX_TRANSITION_CAP + 1), "cap above the core's"),
    (lambda d: d["robots"][0].update(pose=[0.0]), "short pose"),
    (lambda d: d.pop("simulation"), "missing section"),
    (lambda d: d["tasks"][0].update(gain={"type": "tbg", "t0": 0}), "tbg without tf"),
])
def test_json_schema_rejects_broken_scenarios(schema: dict, change, reason: str) -> None:
    data = jsonable(yaml.safe_load((DATA / "scenarios" / "minimal.yaml").read_text(encoding="utf-8")))
    jsonschema.validate(data, schema)
    change(data)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, schema, cls=jsonschema.Draft202012Validator)


def test_schema_to_stdout_is_the_same_schema(schema: dict, capsys) -> None:
    assert cli.main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == schema
    # units and descriptions come along
    radius = schema["$defs"]["CircleTask"]["properties"]["radius"]
    assert radius["unit"] == "m" and radius["exclusiveMinimum"] == 0
    assert schema["$defs"]["Simulation"]["properties"]["transition_cap"]["maximum"] == facts.MAX_TRANSITION_CAP


# --------------------------------------------------------------------------
# to_dict round trip and overrides
# --------------------------------------------------------------------------


def quiet_load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        return load_scenario(path)


@pytest.mark.parametrize("path", BUNDLED + VALID, ids=lambda p: p.name)
def test_to_dict_round_trips(path: Path) -> None:
    s = quiet_load(path)
    base = s if not s.variants else __import__("dataclasses").replace(s, variants=())
    d = s.to_dict()
    assert json.loads(json.dumps(d)) == d
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        assert parse_dict(d, source=s.source) == base
        assert parse_scenario(yaml.safe_dump(d), source=s.source) == base
        for _, _, v in s.variants:
            assert parse_dict(v.to_dict(), source=s.source) == v


def test_with_overrides_equals_the_edited_file(tmp_path: Path) -> None:
    s = quiet_load(DATA / "scenarios" / "circle_phases.yaml")
    changed = s.with_overrides({"tasks.ring_R1.gain.tf": 40, "robots.R2.pose": [1.0, -0.5, 0.25],
                                "simulation.duration": 70.0, "levels.2.damping": 0.05,
                                "tasks.avoid.trigger.activation_distance": 0.6})
    ring = next(t for t in changed.tasks if t.name == "ring_R1")
    assert ring.gain.tf == 40.0 and ring.gain.t0 == 0.0
    assert next(t for t in changed.tasks if t.name == "ring_R2").gain.tf == 20.0  # only the named task
    assert changed.robots[1].pose == (1.0, -0.5, 0.25)
    assert changed.simulation.duration == 70.0
    assert [(lv.level, lv.damping) for lv in changed.levels][1] == (2, 0.05)
    assert next(t for t in changed.tasks if t.name == "avoid").activation.activation_distance == 0.6
    # the same change written in a file gives the same scenario
    d = s.to_dict()
    next(t for t in d["tasks"] if t["name"] == "ring_R1")["gain"]["tf"] = 40
    d["robots"][1]["pose"] = [1.0, -0.5, 0.25]
    d["simulation"]["duration"] = 70.0
    d["levels"]["2"]["damping"] = 0.05
    next(t for t in d["tasks"] if t["name"] == "avoid")["trigger"]["activation_distance"] = 0.6
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(d), encoding="utf-8")
    assert changed == parse_scenario(path.read_text(encoding="utf-8"), source=s.source)
    assert s.with_overrides({}) == s
    # the original is untouched
    assert next(t for t in s.tasks if t.name == "ring_R1").gain.tf == 20.0


@pytest.mark.parametrize("overrides, pieces", [
    ({"tasks.ring_R9.gain.tf": 1}, ["no task named 'ring_R9'", "did you mean 'ring_R"]),
    ({"tasks.ring_R1.gian.tf": 1}, ["unknown key 'gian'", "did you mean 'gain'?"]),
    ({"simulation.duraton": 1}, ["unknown key 'duraton' in simulation", "did you mean 'duration'?"]),
    ({"simulaton.duration": 1}, ["did you mean 'simulation'?"]),
    ({"robots.R7.pose": [0, 0]}, ["no robot named 'R7'"]),
    ({"tasks.ring_R1.gain.tf": -1}, ["tasks[2].gain.tf", "expected tf > t0 = 0 s, got -1"]),
    ({"tasks.ring_R1.radius": "big"}, ["tasks[2].radius", "expected a number > 0 [m], got string 'big'"]),
    ({"levels.7.damping": 0.1}, ["level 7 has no tasks"]),
    ({"simulation.duration.x": 1}, ["simulation.duration is a value"]),
])
def test_with_overrides_errors(overrides: dict, pieces: list[str]) -> None:
    s = quiet_load(DATA / "scenarios" / "circle_phases.yaml")
    with pytest.raises(ScenarioError) as info:
        s.with_overrides(overrides)
    for piece in pieces:
        assert piece in str(info.value), str(info.value)
    assert "(overrides)" in str(info.value)


def test_with_overrides_none_restores_the_default() -> None:
    s = quiet_load(DATA / "scenarios" / "circle_phases.yaml")
    changed = s.with_overrides({"simulation.seed": None, "tasks.avoid.transition": None})
    assert changed.simulation.seed == 0
    avoid = next(t for t in changed.tasks if t.name == "avoid")
    assert (avoid.transition.shape, avoid.transition.duration) == ("abrupt", 0.0)


# --------------------------------------------------------------------------
# Load-time limits (issue 10): exit 2 with file:line from the CLI
# --------------------------------------------------------------------------


def marked(name: str) -> int:
    lines = (BROKEN / name).read_text(encoding="utf-8").splitlines()
    return next(i + 1 for i, line in enumerate(lines) if "# <-- mistake" in line)


@pytest.mark.parametrize("name, pieces", [
    ("deep_nesting.yaml", ["nested too deeply"]),
    ("alias_bomb.yaml", ["f: the document is too large"]),
    ("tbg_tf_tiny.yaml", ["tasks[0].gain.tf", "control_period"]),
    ("formation_radius_overflow.yaml", ["tasks[0].formation_radius", "[m], got 1e+160"]),
    ("transition_cap_too_large.yaml", ["simulation.transition_cap", f"<= {facts.MAX_TRANSITION_CAP}",
                                       "got 2147483648"]),
    ("transition_cap_21.yaml", ["simulation.transition_cap", f"<= {facts.MAX_TRANSITION_CAP}"]),
    ("too_many_steps.yaml", ["simulation.duration", "at most 2147483647 control ticks"]),
    ("dt_tiny_not_multiple.yaml", ["simulation.control_period", "integration steps per control period"]),
    ("waypoint_speed_tiny.yaml", ["obstacles[0].speed", "finite waypoint times"]),
    ("variant_null_misspelt_key.yaml", ["variants[0].obstacles.cart.veloity", "did you mean 'velocity'?"]),
    ("task_name_too_long.yaml", ["tasks[0].name", f"at most {facts.MAX_NAME_LENGTH} characters"]),
    ("waypoint_times_subnormal.yaml", ["obstacles[0].times[0]", "finite velocity"]),
    ("waypoint_speed_same_time.yaml", ["obstacles[0].speed", "finite velocity"]),
    ("rejoin_time_tiny.yaml", ["tasks[1].rejoin_time", "control_period"]),
])
def test_load_time_limits_exit_2_with_line(name: str, pieces: list[str], capsys) -> None:
    assert cli.main(["validate", str(BROKEN / name)]) == 2
    err = capsys.readouterr().err
    assert f"{name}:{marked(name)}: " in err, err
    assert "Traceback" not in err
    for piece in pieces:
        assert piece in err, err


def test_transition_cap_range_is_the_cores() -> None:
    _core.Controller(1, transition_cap=facts.MAX_TRANSITION_CAP)
    with pytest.raises(teamstack.TeamstackError):
        _core.Controller(1, transition_cap=facts.MAX_TRANSITION_CAP + 1)
    text = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks: [{name: g, kind: goal, robots: R1, target: [1, 2], level: 1}]\n"
            "simulation: {duration: 1, transition_cap: %d}\n")
    assert parse_scenario(text % facts.MAX_TRANSITION_CAP).simulation.transition_cap == facts.MAX_TRANSITION_CAP
    with pytest.raises(ScenarioError, match="simulation.transition_cap"):
        parse_scenario(text % (facts.MAX_TRANSITION_CAP + 1))


def test_name_length_limit_boundary() -> None:
    text = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks: [{name: %s, kind: goal, robots: R1, target: [1, 2], level: 1}]\n"
            "simulation: {duration: 1}\n")
    n = facts.MAX_NAME_LENGTH
    assert parse_scenario(text % ("t" * n)).tasks[0].name == "t" * n
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text % ("t" * (n + 1)))
    assert (info.value.line, info.value.key) == (2, "tasks[0].name")
    # an expansion that makes the name too long is refused too
    two = text.replace("robots: R1, target: [1, 2]", "targets: {R1: [1, 2], R2: [0, 0]}").replace(
        "pose: [0, 0]}]", "pose: [0, 0]}, {name: R2, model: single_integrator, pose: [1, 0]}]")
    with pytest.raises(ScenarioError, match="once expanded"):
        parse_scenario(two % ("t" * n))


def test_step_count_boundary() -> None:
    text = ("robots: [{name: R1, model: single_integrator, pose: [0, 0]}]\n"
            "tasks: [{name: g, kind: goal, robots: R1, target: [1, 2], level: 1}]\n"
            "simulation: {duration: %r, dt: 1.0, control_period: 1.0}\n")
    assert parse_scenario(text % float(facts.MAX_STEPS - 1)).simulation.duration == facts.MAX_STEPS - 1
    with pytest.raises(ScenarioError, match="control ticks"):
        parse_scenario(text % float(facts.MAX_STEPS))
    assert math.isfinite(facts.MAX_MAGNITUDE)


# --------------------------------------------------------------------------
# docs/scenarios.md against the schema
# --------------------------------------------------------------------------

DOC = Path(__file__).parents[1] / "docs" / "scenarios.md"


def first_group(pattern: str, line: str) -> str:
    """The first group of ``pattern`` matched at the start of ``line`` (which must match)."""
    m = re.match(pattern, line)
    assert m is not None, (pattern, line)
    return m.group(1)


def model_keys(model: Any) -> list[str]:
    """The keys of a registry entry's model (which must have one)."""
    assert model is not None
    return model.keys()


def doc_tables() -> dict[str, list[list[str]]]:
    """Keys of each `| key |` table of docs/scenarios.md, by the heading above it."""
    out: dict[str, list[list[str]]] = {}
    rows: Any
    heading, rows, in_table = "", None, False
    for line in DOC.read_text(encoding="utf-8").splitlines() + [""]:
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        if line.startswith("| key |"):
            rows, in_table = [], True
            out.setdefault(heading, []).append(rows)
            continue
        if in_table:
            if not line.startswith("|"):
                in_table = False
            elif not line.startswith("|---"):
                rows.append(first_group(r"\|\s*`([^`]+)`", line))
    return out


def test_doc_key_tables_match_the_schema() -> None:
    from teamstack.scenario import models as m
    from teamstack.scenario.registry import GAINS

    tables = doc_tables()
    expected = {
        "Top level": [m.DocumentBase.keys()],
        "Robots": [m.SingleIntegratorRobot.keys(),
                   [k for k in m.UnicycleRobot.keys() if k not in m.SingleIntegratorRobot.keys()]],
        "Obstacles": [m.Obstacle.keys()],
        "Tasks": [m.TaskCommon.keys()],
        "Gain": [list(dict.fromkeys(k for g in GAINS for k in model_keys(g.model)))],
        "Activation": [m.Window.keys(), m.Trigger.keys(), m.Barrier.keys()],
        "Limits": [m.Limits.keys()],
        "Transition": [m.Transition.keys()],
        "Levels": [m.Level.keys()],
        "Simulation": [m.Simulation.keys()],
        "Events": [m._EventBase.keys()],
        "Variants": [m.Variant.keys()],
    }
    assert set(tables) == set(expected)
    for heading, keys in expected.items():
        assert [sorted(t) for t in tables[heading]] == [sorted(k) for k in keys], heading


def test_doc_kinds_table_matches_the_registry() -> None:
    from teamstack.scenario.registry import TASK_KINDS

    text = DOC.read_text(encoding="utf-8")
    table = text[text.index("| kind | e(q) |"):].split("\n\n")[0].splitlines()[2:]
    rows = {first_group(r"\|\s*`(\w+)`", r): r for r in table}
    assert list(rows) == list(TASK_KINDS.names())
    for kind in TASK_KINDS:
        for key in model_keys(kind.model):
            assert f"`{key}" in rows[kind.name], (kind.name, key)


def test_doc_shows_the_editor_schema_line() -> None:
    assert "# yaml-language-server: $schema=./scenario.schema.json" in DOC.read_text(encoding="utf-8")
