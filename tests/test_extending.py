"""A task kind registered from Python (a Custom-based one) runs from a scenario file
like a built-in kind: validated by the schema, expanded, built and simulated
(docs/extending.md)."""

from __future__ import annotations

from typing import Annotated

import numpy as np
import pytest

import teamstack as ts
from teamstack import cli
from teamstack.errors import ScenarioError
from teamstack.scenario import json_schema, registry, schema
from teamstack.tasks import Custom


class HoldYParams(schema.Section):
    y: Annotated[float, schema.number("height to hold", unit="m")]


def build(spec, scenario, idx):
    i, y = idx[0], spec.params["y"]
    return Custom(1, value=lambda q, t: [q[i, 1] - y],
                  jacobian=lambda q, t: np.eye(1, 2 * len(q), 2 * i + 1), robots=[i], name=spec.name)


@pytest.fixture
def hold_y():
    kind = registry.register_task_kind(registry.TaskKind("hold_y", "keep a robot at a height", HoldYParams,
                                                         build=build, meta={"geometry": lambda s: {}}))
    yield kind
    registry.TASK_KINDS.unregister("hold_y")


SCENARIO = """\
robots:
  - {name: R1, model: single_integrator, pose: [0.0, -0.4]}
  - {name: R2, model: single_integrator, pose: [1.0, 1.2]}
tasks:
  - {name: hold, kind: hold_y, robots: [R1, R2], y: 0.5, level: 1, gain: {type: constant, alpha: 2.0}}
  - {name: go, kind: goal, robots: R1, target: [2.0, 0.0], level: 2}
simulation: {duration: 3.0, dt: 0.001, control_period: 0.001}
"""


def test_custom_kind_runs_from_a_scenario_file(hold_y, tmp_path) -> None:
    path = tmp_path / "hold.yaml"
    path.write_text(SCENARIO, encoding="utf-8")
    s = ts.load_scenario(path)
    assert [(t.name, t.kind, t.params) for t in s.tasks[:2]] == [("hold_R1", "hold_y", {"y": 0.5}),
                                                               ("hold_R2", "hold_y", {"y": 0.5})]
    r = ts.simulate(s)
    # level 1 alone decides y: e = y - y* decays as exp(-alpha t) (closed form, alpha = 2)
    for j, y0 in ((0, -0.4), (1, 1.2)):
        expected = 0.5 + (y0 - 0.5) * np.exp(-2.0 * r.t)
        np.testing.assert_allclose(r.q[:, j, 1], expected, atol=2e-3 * abs(y0 - 0.5))
    # the goal acts in the null space: x of R1 goes as exp(-t) towards 2, y stays held
    np.testing.assert_allclose(r.q[:, 0, 0], 2.0 * (1.0 - np.exp(-r.t)), atol=4e-3)
    assert parse_back(s) == s
    # the CLI runs it too
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plot", "--quiet"]) == 0


def parse_back(s):
    return ts.scenario.parse_dict(s.to_dict(), source=s.source)


def test_custom_kind_is_validated_and_in_the_json_schema(hold_y) -> None:
    with pytest.raises(ScenarioError) as info:
        ts.scenario.parse_scenario(SCENARIO.replace("y: 0.5", "y: high"), source="h.yaml")
    assert str(info.value).startswith("h.yaml:5: tasks[0].y: expected a number [m], got string 'high'")
    with pytest.raises(ScenarioError, match=r"unknown key 'yy' in a hold_y task; did you mean 'y'\?"):
        ts.scenario.parse_scenario(SCENARIO.replace("y: 0.5", "yy: 0.5"))
    with pytest.raises(ScenarioError, match=r"'y' is not a parameter of a goal task"):
        ts.scenario.parse_scenario(SCENARIO.replace("target: [2.0, 0.0]", "target: [2.0, 0.0], y: 1"))
    assert "HoldYTask" in json_schema()["$defs"]


def test_unregistered_kind_is_unknown_again(hold_y) -> None:
    registry.TASK_KINDS.unregister("hold_y")
    try:
        with pytest.raises(ScenarioError, match="unknown task kind 'hold_y'"):
            ts.scenario.parse_scenario(SCENARIO)
    finally:
        registry.register_task_kind(hold_y)
