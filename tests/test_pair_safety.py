"""Robot pairs kept apart by pair-avoidance tasks: their safety distance, the
clearance to it and its contacts in the simulation summary and in runs.parquet.

Expected values come from closed forms (two robots approaching each other at
constant speed) and from numpy on the saved trajectories, not from the code
under test.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import teamstack as ts
from teamstack.errors import InvalidArgumentError, RobotIndexError
from teamstack.results import SimulationResult, load_result

DT = 0.01
T = np.round(np.arange(0.0, 2.0 + DT / 2, DT), 12)
RADIUS = 0.105   # (radii and distances put no contact boundary on a sample time)
SAFETY = 0.305


def _approach(pair_safety, radius=RADIUS) -> SimulationResult:
    """R1 from (-1, 0) and R2 from (1, 0) meet at the origin at t = 1 s (unit speed each)
    and pass through each other; R3 stays far away at (0, 5). Centre distance |2 - 2t|."""
    K = T.size
    q = np.zeros((K, 3, 2))
    q[:, 0, 0] = -1.0 + T
    q[:, 1, 0] = 1.0 - T
    q[:, 2, 1] = 5.0
    qdot = np.zeros_like(q)
    qdot[:, 0, 0], qdot[:, 1, 0] = 1.0, -1.0
    return SimulationResult(t=T, q=q, qdot=qdot, robot_names=["R1", "R2", "R3"],
                            radius=[radius] * 3, pair_safety=pair_safety)


def _inside(t_lo: float, t_hi: float) -> int:
    """Samples strictly inside the open interval (t_lo, t_hi)."""
    return int(np.sum((T > t_lo + 1e-9) & (T < t_hi - 1e-9)))


def test_pair_clearance_between_bodies_closed_form():
    r = _approach([{"robots": ["R2", "R1"], "safety_distance": SAFETY, "between": "bodies"}])
    p12, p13, p23 = r.summary["robot_pairs"]
    assert p12["robots"] == ["R1", "R2"]
    # body to body |2 - 2t| - 2 r, minus d_s: smallest -(2 r + d_s) at t = 1
    assert p12["safety_distance"] == SAFETY and p12["between"] == "bodies"
    assert p12["min_clearance"] == pytest.approx(-(2 * RADIUS + SAFETY), abs=1e-12)
    assert p12["min_clearance_time"] == pytest.approx(1.0)
    # negative while |2 - 2t| < 2 r + d_s = 0.515, i.e. t in (0.7425, 1.2575): entered once
    assert p12["safety_contact_events"] == 1 and p12["safety_contact_initial"] == 0
    assert p12["safety_contact_samples"] == _inside(0.7425, 1.2575) == 51
    # pairs no task keeps apart carry no safety distance
    assert "safety_distance" not in p13 and "min_clearance" not in p23
    # the body contacts are the same function with d_s = 0: |2 - 2t| < 0.21, t in (0.895, 1.105)
    c = r.summary["body_contacts"]
    assert c["events"] == 1 and c["samples"] == _inside(0.895, 1.105) == 21
    assert c["min_clearance"] == pytest.approx(-2 * RADIUS, abs=1e-12)


def test_pair_clearance_between_centres_closed_form():
    r = _approach([{"robots": ["R1", "R2"], "safety_distance": SAFETY, "between": "centres"}])
    p12 = r.summary["robot_pairs"][0]
    assert p12["min_clearance"] == pytest.approx(-SAFETY, abs=1e-12)
    # |2 - 2t| < 0.305: t in (0.8475, 1.1525)
    assert p12["safety_contact_samples"] == _inside(0.8475, 1.1525) == 31 and p12["safety_contact_events"] == 1


def test_several_tasks_on_one_pair_report_the_largest_safety_distance(tmp_path):
    r = _approach([{"robots": ["R1", "R2"], "safety_distance": 0.2, "between": "centres"},
                   {"robots": ["R2", "R1"], "safety_distance": 0.4, "between": "centres"}])
    p12 = r.summary["robot_pairs"][0]
    assert p12["safety_distance"] == 0.4 and p12["min_clearance"] == pytest.approx(-0.4, abs=1e-12)
    # the safety distances are kept with the saved result
    back = load_result(r.save(tmp_path / "r"))
    assert back.summary["robot_pairs"] == r.summary["robot_pairs"]


def test_contact_at_the_start_and_no_contact():
    start = _approach([{"robots": ["R1", "R2"], "safety_distance": 2.5, "between": "centres"}])
    p = start.summary["robot_pairs"][0]
    # |2 - 2t| < 2.5 from the first sample on: initial, never entered later
    assert p["safety_contact_initial"] == 1 and p["safety_contact_events"] == 0
    assert p["safety_contact_samples"] == T.size
    far = _approach([{"robots": ["R1", "R3"], "safety_distance": 0.5, "between": "bodies"}])
    p13 = far.summary["robot_pairs"][1]
    # R1 (-1 + t, 0) and R3 (0, 5): closest at t = 1, 5 - 2 r - d_s
    assert p13["min_clearance"] == pytest.approx(5.0 - 2 * RADIUS - 0.5, abs=1e-12)
    assert p13["safety_contact_samples"] == 0 and p13["safety_contact_events"] == 0


@pytest.mark.parametrize("entry, error", [
    ({"robots": ["R1", "R9"], "safety_distance": 0.3}, RobotIndexError),
    ({"robots": ["R1", "R1"], "safety_distance": 0.3}, InvalidArgumentError),
    ({"robots": ["R1", "R2"], "safety_distance": -1.0}, InvalidArgumentError),
    ({"robots": ["R1", "R2"], "safety_distance": 0.3, "between": "edges"}, InvalidArgumentError),
    ({"robots": ["R1"], "safety_distance": 0.3}, InvalidArgumentError),
])
def test_bad_pair_safety_is_refused(entry, error):
    with pytest.raises(error, match=r"pair_safety\[0\]"):
        _approach([entry])


def test_simulated_pairs_and_sweep_columns_match_the_trajectories(tmp_path):
    """Experiment 1's pair-avoidance task (R1-R2; its safety distance and distance from the
    scenario): the summary and the runs.parquet columns against numpy on the saved trajectories."""
    pq = pytest.importorskip("pyarrow.parquet")
    study = ts.sweep.load_study("exp1_montecarlo")
    study = dataclasses.replace(study, sweep=study.sweep.model_copy(update={"runs": 2}))
    ts.sweep(study, tmp_path / "s", serial=True, save_trajectories=True, progress=False)  # type: ignore[operator]
    rows = pq.read_table(tmp_path / "s" / "runs.parquet").to_pylist()
    exp1 = ts.load_scenario("exp1")
    pair = next(t for t in exp1.tasks if t.kind == "pair_avoidance" and set(t.robots) == {"R1", "R2"})
    ds, between = pair.params["safety_distance"], pair.params["between"]
    radius = {r.name: r.radius for r in exp1.robots}
    obstacle_ds = exp1.obstacles[0].safety_distance
    contacts = []
    for row in rows:
        saved = load_result(tmp_path / "s" / "trajectories" / f"run-{row['run']:07d}")
        if between == "bodies":  # body to body: axle centres minus the body radii
            dist = (np.linalg.norm(saved.pose[:, 0, :2] - saved.pose[:, 1, :2], axis=1)
                    - radius["R1"] - radius["R2"])
        else:
            dist = np.linalg.norm(saved.q[:, 0] - saved.q[:, 1], axis=1)
        d = dist - ds
        inside = d < 0
        assert row["pair.R1.R2.safety_distance"] == ds
        assert row["pair.R1.R2.min_clearance"] == pytest.approx(d.min(), abs=1e-12)
        assert row["pair.R1.R2.safety_contact"] == bool(inside.any())
        assert row["pair.R1.R2.safety_contact_events"] == int(np.sum(inside[1:] & ~inside[:-1]))
        assert "pair.R1.R3.min_clearance" not in row  # no task keeps R1 and R3 apart
        obstacle = np.min(np.linalg.norm(saved.q[:, :, None] - saved.obstacle_position[:, None], axis=-1)) \
            - obstacle_ds
        assert row["success.clear"] == bool(obstacle >= 0.0 and d.min() >= 0.0)
        contacts.append(bool(inside.any()))
    text, figures = ts.sweep.report(tmp_path / "s")
    assert f"R1-R2 closer than its safety distance in {sum(contacts)}/2 ok runs" in text
    assert "pair.R1.R2.min_clearance" in text and "pair.R1.R2.safety_distance" not in text
    assert (tmp_path / "s" / "distributions.png") in figures
