"""A scenario's pair_avoidance entry over three or more robots in barrier form is one task
over every pair (the core's PairAvoidanceSet, docs/scenarios.md, docs/design.md#crowds).

The reference is the same scenario with the pairs written out one entry per pair
(``robots: [a, b]``: the core's PairAvoidance task per pair, whose rows the controller
builds through another code path): the runs must agree, and the set's logged value must
be the smallest pair error recomputed here from the trajectories. Triggered (the paper's
scenarios), ramped and yielding entries keep one task per pair.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import teamstack as ts
from teamstack import _core
from teamstack.scenario import parse_scenario
from teamstack.scenario.registry import TASK_KINDS
from teamstack.sim.simulate import build_controller

DATA = Path(__file__).parent / "data"
FIVE = DATA / "five_limits.yaml"


def _doc(path: Path) -> dict[str, Any]:
    return yaml.safe_load(path.read_text(encoding="utf-8"))


def _bundled_text(name: str) -> str:
    root = Path(ts.__file__).resolve().parent / "scenario" / "bundled"
    return (root / f"{name}.yaml").read_text(encoding="utf-8")


def _written_out(doc: dict[str, Any], entry: str) -> dict[str, Any]:
    """The document with the pair_avoidance entry ``entry`` replaced by one entry per pair."""
    out = dict(doc)
    names = [r["name"] for r in doc["robots"]]
    tasks = []
    for t in doc["tasks"]:
        if t.get("name") != entry:
            tasks.append(t)
            continue
        robots = names if t["robots"] == "all" else list(t["robots"])
        for i, a in enumerate(robots):
            for b in robots[i + 1:]:
                tasks.append({**t, "name": f"{entry}_{a}_{b}", "robots": [a, b]})
    out["tasks"] = tasks
    return out


def _parse(doc: dict[str, Any], name: str) -> Any:
    return parse_scenario(yaml.safe_dump(doc, sort_keys=False), name=name)


def _footprint(robot: Any) -> float:
    """r + b: the disc about the controlled point that contains the body (docs/design.md#limits)."""
    return float(robot.radius + (robot.lookahead if robot.model == "unicycle" else 0.0))


def test_barrier_entry_over_all_robots_is_one_set_with_the_footprints() -> None:
    spec = ts.load_scenario(FIVE)
    apart = [t for t in spec.tasks if t.kind == "pair_avoidance"]
    assert [(t.name, t.robots) for t in apart] == [("apart", ("A", "B", "C", "D", "E"))]
    assert apart[0].barrier == 2.0 and apart[0].params["safety_distance"] == 0.05
    built = TASK_KINDS["pair_avoidance"].make(apart[0], spec, list(range(5)))
    assert isinstance(built, _core.PairAvoidanceSet)
    assert built.robots == [0, 1, 2, 3, 4]
    assert built.radii == pytest.approx([_footprint(r) for r in spec.robots], abs=1e-15)
    # 'between: centres' keeps the paper's centre distances: zero footprints
    doc = _doc(FIVE)
    doc["tasks"] = [{**t, "between": "centres"} if t["name"] == "apart" else t for t in doc["tasks"]]
    centres = _parse(doc, "five_centres")
    t = next(t for t in centres.tasks if t.name == "apart")
    assert TASK_KINDS["pair_avoidance"].make(t, centres, list(range(5))).radii == [0.0] * 5
    # a subset of three robots is a set over those three
    doc = _doc(FIVE)
    doc["tasks"] = [{**t, "robots": ["A", "C", "E"]} if t["name"] == "apart" else t for t in doc["tasks"]]
    sub = _parse(doc, "five_sub")
    assert [(t.name, t.robots) for t in sub.tasks if t.kind == "pair_avoidance"] == [("apart", ("A", "C", "E"))]


@pytest.mark.parametrize("change, pairs", [
    ({"trigger": {}, "barrier": None}, 10),                   # the paper's switched equality tasks
    ({"active": {"start": 1.0}, "transition": {"duration": 0.5}}, 10),  # a ramp: per pair, from the rest's motion
    ({"active": {"start": 1.0}}, 1),                          # an abrupt window: the set
])
def test_triggered_and_ramped_entries_keep_one_task_per_pair(change: dict[str, Any], pairs: int) -> None:
    doc = _doc(FIVE)
    tasks = []
    for t in doc["tasks"]:
        if t["name"] == "apart":
            t = {k: v for k, v in {**t, **change}.items() if v is not None}
        tasks.append(t)
    doc["tasks"] = tasks
    spec = _parse(doc, "five_variant")
    apart = [t for t in spec.tasks if t.kind == "pair_avoidance"]
    assert len(apart) == pairs
    if pairs > 1:
        assert [t.name for t in apart][:2] == ["apart_A_B", "apart_A_C"] and all(len(t.robots) == 2 for t in apart)


def test_paper_scenarios_keep_their_triggered_pair_tasks() -> None:
    for name in ("fig1", "fig2", "exp1", "exp2"):
        spec = ts.load_scenario(name)
        for t in spec.tasks:
            if t.kind == "pair_avoidance":
                assert len(t.robots) == 2 and t.activation.mode == "trigger" and t.barrier is None, (name, t.name)


def _smallest_pair_error(q: np.ndarray, radii: np.ndarray, ds: float) -> np.ndarray:
    n = q.shape[1]
    iu = np.triu_indices(n, 1)
    d = np.linalg.norm(q[:, iu[0]] - q[:, iu[1]], axis=2) - radii[iu[0]] - radii[iu[1]] - ds
    return d.min(axis=1)


@pytest.mark.parametrize("name", ["five", "crowd8"])
def test_set_run_equals_the_run_with_every_pair_written_out(name: str) -> None:
    doc = _doc(FIVE) if name == "five" else yaml.safe_load(_bundled_text(name))
    entry = "apart"
    s_set = _parse(doc, name)
    s_pairs = _parse(_written_out(doc, entry), name + "_pairs")
    n = len(s_set.robots)
    assert sum(t.kind == "pair_avoidance" for t in s_set.tasks) == 1
    assert sum(t.kind == "pair_avoidance" for t in s_pairs.tasks) == n * (n - 1) // 2
    r_set, r_pairs = ts.simulate(s_set), ts.simulate(s_pairs)
    scale = max(1.0, float(np.abs(r_pairs.qdot).max()))
    np.testing.assert_allclose(r_set.qdot, r_pairs.qdot, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(r_set.pose, r_pairs.pose, rtol=0, atol=1e-8)
    # clearance reporting: every pair of the set carries the task's safety distance
    a, b = r_set.summary, r_pairs.summary
    pa = {tuple(p["robots"]): p for p in a["robot_pairs"]}
    pb = {tuple(p["robots"]): p for p in b["robot_pairs"]}
    assert pa.keys() == pb.keys() and len(pa) == n * (n - 1) // 2
    for key, p in pb.items():
        assert pa[key]["safety_distance"] == p["safety_distance"] == 0.05
        assert pa[key]["min_clearance"] == pytest.approx(p["min_clearance"], abs=1e-8)
    assert a["body_contacts"]["events"] == b["body_contacts"]["events"]
    assert a["body_contacts"]["min_clearance"] == pytest.approx(b["body_contacts"]["min_clearance"], abs=1e-8)
    # the set's value: the smallest pair error, recomputed from the controlled points
    radii = np.array([_footprint(r) for r in s_set.robots])
    np.testing.assert_allclose(r_set.task_error[entry][:, 0], _smallest_pair_error(r_set.q, radii, 0.05),
                               rtol=0, atol=1e-9)
    # status() after the run: one entry for the set, its value the smallest pair error
    ctrl, _, _ = build_controller(s_set)
    q0 = np.array([r.pose[:2] for r in s_set.robots], float)
    th = np.array([r.pose[2] for r in s_set.robots], float)
    b_pts = q0 + np.column_stack([np.cos(th), np.sin(th)]) * np.array(
        [r.lookahead if r.model == "unicycle" else 0.0 for r in s_set.robots])[:, None]
    ctrl.step(0.0, b_pts.ravel(), headings=th)
    st = [e for e in ctrl.status() if e.name == entry]
    assert len(st) == 1 and st[0].kind == "pair_avoidance"
    assert st[0].error_norm == pytest.approx(abs(_smallest_pair_error(b_pts[None], radii, 0.05)[0]), abs=1e-12)


def test_crowd64_is_one_set_and_its_goals() -> None:
    spec = ts.load_scenario("crowd64")
    kinds = [t.kind for t in spec.tasks]
    assert kinds.count("pair_avoidance") == 1 and kinds.count("goal") == 64 and len(kinds) == 65
