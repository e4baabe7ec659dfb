"""Each constant, default and formula has one definition, in the core; the Python
layer reads it from there. These tests check the exported values against
independent computations and that the Python layer uses them."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import teamstack as ts
from teamstack import _core
from teamstack.scenario import loader

ROOT = Path(__file__).resolve().parents[1]


def test_version_is_the_cmake_project_version():
    m = re.search(r"project\(teamstack VERSION ([0-9.]+)", (ROOT / "CMakeLists.txt").read_text())
    assert m is not None
    assert ts.__version__ == _core.__version__ == m.group(1)
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert re.search(r'^version\s*=', pyproject, re.M) is None  # no second copy
    assert 'dynamic = ["version"]' in pyproject


def test_tbg_peak_constant_is_the_small_delta_limit():
    # α_max · T · δ^{1/3} → 10·5^{−2/3} as δ → 0, against the core's exact peak (golden section)
    assert _core.TBG_PEAK_CONSTANT == pytest.approx(10.0 * 5.0 ** (-2.0 / 3.0), rel=1e-15)
    for delta, rel in ((1e-9, 1e-3), (1e-12, 1e-4)):
        peak = ts.gains.TBG(0.0, 2.0, 0.0, delta).peak_alpha * 2.0 * delta ** (1.0 / 3.0)
        assert peak == pytest.approx(_core.TBG_PEAK_CONSTANT, rel=rel)
    assert loader.TBG_PEAK == _core.TBG_PEAK_CONSTANT


def test_presets_are_the_core_presets():
    assert set(_core.ROBOT_PRESETS) == {"create1", "create2"}
    for name, p in _core.ROBOT_PRESETS.items():
        r = _core.RobotParams.preset(name)
        assert (r.model, r.axle_length, r.wheel_diameter, r.max_wheel_speed) == (
            "unicycle", p["axle_length"], p["wheel_diameter"], p["max_wheel_speed"])
    assert loader.PRESETS == _core.ROBOT_PRESETS
    # iRobot Create 2 (paper Sec. V): 235 mm between the wheels, 72 mm wheels
    assert _core.ROBOT_PRESETS["create2"]["axle_length"] == 0.235
    assert _core.ROBOT_PRESETS["create2"]["wheel_diameter"] == 0.072
    # the default unicycle geometry is the first preset's
    r = _core.RobotParams("unicycle")
    assert (r.axle_length, r.wheel_diameter) == (_core.ROBOT_PRESETS["create1"]["axle_length"],
                                                 _core.ROBOT_PRESETS["create1"]["wheel_diameter"])


def test_defaults_are_the_core_defaults():
    from teamstack.scenario import facts  # where the scenario format reads the core's numbers

    assert facts.DEFAULT_DELTA == _core.DEFAULT_DELTA == ts.gains.TBG(0.0, 1.0).delta
    assert facts.DEFAULT_TRANSITION_CAP == _core.DEFAULT_TRANSITION_CAP == ts.Controller(1).transition_cap
    assert facts.EARLY_MARGIN == _core.EARLY_MARGIN
    assert facts.DEFAULT_LOOKAHEAD == _core.DEFAULT_LOOKAHEAD == _core.RobotParams().lookahead
    assert facts.DEFAULT_DT == _core.DEFAULT_DT
    assert facts.TBG_PEAK == _core.TBG_PEAK_CONSTANT


def test_early_policy_default_switch_on_distance_is_the_margin():
    """Without activation_distance, the early trigger switches on once the error
    (distance − d_s) drops below EARLY_MARGIN while the rest approaches."""
    ds, margin = 0.3, _core.EARLY_MARGIN
    on_at = []
    for distance in (ds + margin + 0.01, ds + margin - 0.01):
        c = ts.Controller(1)
        c.add_level()
        c.add_level()
        c.add_task(ts.tasks.Obstacle(0, (0.0, 0.0), ds, name="obs"), 1, policy="early")
        c.add_task(ts.tasks.Goal(0, (0.0, 0.0), name="goal"), 2)  # drives straight at it
        c.step(0.0, np.array([[distance, 0.0]]))
        on_at.append(c.status()[0].activations == 1)
    assert on_at == [False, True]


def test_regular_polygon_targets_from_the_core():
    # N robots on a circle of radius R: adjacent distances sum to 2 N R² sin²(π/N); variance R²/2 each
    s = loader.parse_scenario("""
robots:
  - {name: R1, model: single_integrator, pose: [1, 0]}
  - {name: R2, model: single_integrator, pose: [0, 1]}
  - {name: R3, model: single_integrator, pose: [-1, 0]}
  - {name: R4, model: single_integrator, pose: [0, -1]}
  - {name: R5, model: single_integrator, pose: [0.5, 0.5]}
tasks:
  - {name: var, kind: variance, level: 1, formation_radius: 0.8}
  - {name: adj, kind: adjacent_distance, level: 2, formation_radius: 0.8}
simulation: {duration: 1.0}
""", source="<polygon>")
    params = {t.name: t.params for t in s.tasks}
    assert params["var"]["target"] == pytest.approx((0.32, 0.32), rel=1e-15)
    assert params["adj"]["target"] == pytest.approx(2 * 5 * 0.64 * math.sin(math.pi / 5) ** 2, rel=1e-14)


def test_obstacle_path_evaluated_by_the_core():
    ob = loader.ObstacleSpec("walker", (0.0, 0.0), 0.2, motion="waypoints",
                             waypoints=((0.0, 0.0), (2.0, 0.0), (2.0, 4.0)), times=(0.0, 4.0, 8.0))
    t = np.array([-1.0, 0.0, 1.0, 4.0, 6.0, 8.0, 9.0])
    expected = np.array([[0, 0], [0, 0], [0.5, 0], [2, 0], [2, 2], [2, 4], [2, 4]], float)
    np.testing.assert_allclose(ob.path().positions(t), expected, rtol=0, atol=1e-15)
    assert ob.position_at(6.0) == pytest.approx((2.0, 2.0))
    assert ob.velocity_at(5.0) == pytest.approx((0.0, 1.0))


def test_result_residual_is_the_core_closed_form():
    res = ts.simulate(ts.load_scenario("fig1"))
    for i, name in enumerate(res.task_names):
        if not res.is_tbg(i):
            continue
        t0, tf, d, a0 = res.tbg_t0[i], res.tbg_tf[i], res.delta[i], res.tbg_alpha0[i] or 0.0
        assert t0 is not None and tf is not None and d is not None  # a TBG task
        k = int(np.argmin(np.abs(res.t - t0)))
        e0 = float(np.linalg.norm(res.task_error[name][k]))
        if math.isfinite(e0):
            assert res.tbg_residual(i) == pytest.approx(e0 * math.exp(-a0 * (tf - t0)) * d / (1 + d), rel=1e-12)
