"""Scenario.to_dict writes a waypoint obstacle back in the form it was written.

An obstacle given ``speed`` along its waypoints is written back with that
``speed`` (the times the loader derives from it are not written), one given
``times`` with its times; either parses back to an equal scenario. The times
expected here are distances over the speed, worked out by hand.
"""

from __future__ import annotations

import math

import pytest
import yaml

from teamstack.scenario import parse_dict, parse_scenario

BASE = """
robots:
  - {{name: R1, model: single_integrator, pose: [0.0, 0.0]}}
obstacles:
  - name: walker
    position: [0.0, 0.0]
    safety_distance: 0.2
    waypoints: [[3.0, 0.0], [3.0, 4.0]]
    {motion}
tasks:
  - {{name: go, kind: goal, robots: R1, target: [1.0, 1.0], level: 2}}
  - {{name: avoid, kind: obstacle, robots: R1, obstacle: walker, level: 1}}
simulation: {{duration: 2.0, dt: 0.01}}
"""


def _walker(d: dict) -> dict:
    return next(o for o in d["obstacles"] if o["name"] == "walker")


def test_speed_is_written_back_as_speed() -> None:
    s = parse_scenario(BASE.format(motion="speed: 0.5"))
    ob = s.obstacle("walker")
    assert ob.speed == 0.5
    assert ob.times == pytest.approx((0.0, 3.0 / 0.5, 3.0 / 0.5 + 4.0 / 0.5))  # (0, 6, 14) s
    written = _walker(s.to_dict())
    assert written["speed"] == 0.5 and "times" not in written
    assert written["waypoints"] == [[3.0, 0.0], [3.0, 4.0]]
    again = parse_dict(s.to_dict())
    assert again == s and again.obstacle("walker").speed == 0.5
    assert parse_scenario(yaml.safe_dump(s.to_dict())) == s
    assert _walker(again.to_dict()) == written  # the same form on every round trip


def test_times_are_written_back_as_times() -> None:
    s = parse_scenario(BASE.format(motion="times: [2.0, 5.0]"))
    ob = s.obstacle("walker")
    assert ob.speed is None and ob.times == (0.0, 2.0, 5.0)
    written = _walker(s.to_dict())
    assert written["times"] == [2.0, 5.0] and "speed" not in written
    assert parse_dict(s.to_dict()) == s


def test_an_override_of_the_speed_changes_the_times() -> None:
    s = parse_scenario(BASE.format(motion="speed: 0.5"))
    faster = s.with_overrides({"obstacles.walker.speed": 2.0})
    ob = faster.obstacle("walker")
    assert ob.speed == 2.0 and ob.times == pytest.approx((0.0, 1.5, 3.5))
    assert math.isclose(ob.position_at(1.5)[0], 3.0) and _walker(faster.to_dict())["speed"] == 2.0
