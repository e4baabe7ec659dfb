"""API edges (issue 10, item 8): NaN, ±inf, negative, huge and subnormal values at the
edges of the Python API are refused where they enter, with an InvalidArgumentError
naming the parameter, or give finite results; none is read as "default" or turns into
inf/NaN later. Expected values are closed forms. The same checks of the core without
Python are in cpp/tests/test_edges.cpp (also run under the sanitizers)."""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
import pytest

import teamstack as ts
from teamstack import errors as E
from teamstack import tasks as T
from teamstack.gains import TBG, Constant

NAN = float("nan")
INF = float("inf")
NASTY = [NAN, INF, -INF, -1.0]


def refused(fn, *words):
    with pytest.raises(E.InvalidArgumentError) as info:
        fn()
    assert isinstance(info.value, ValueError)
    for w in words:
        assert w in str(info.value), f"{w!r} not in {str(info.value)!r}"
    return str(info.value)


# ---------------------------------------------------------------------------
# Controller.add_task / insert: optional values are None or checked, never NaN = default
# ---------------------------------------------------------------------------


def pair_controller(**kw):
    c = ts.Controller(2)
    c.add_level()
    c.add_task(T.PairAvoidance(0, 1, 0.3, name="apart"), 1, policy="early", **kw)
    return c


def rejoin_controller(rejoin_time):
    c = pair_controller()
    c.add_task(T.Goal(0, (1.0, 1.0), name="reach"), 1, yield_to=["apart"], rejoin_time=rejoin_time)
    return c


@pytest.mark.parametrize("value", NASTY, ids=["nan", "inf", "-inf", "negative"])
def test_add_task_activation_distance_refused(value):
    refused(lambda: pair_controller(activation_distance=value), "activation_distance")


@pytest.mark.parametrize("value", NASTY + [0.0, 1e-320], ids=["nan", "inf", "-inf", "negative", "zero", "subnormal"])
def test_add_task_rejoin_time_refused(value):
    refused(lambda: rejoin_controller(value), "rejoin_time")


def test_insert_activation_distance_nan_refused():
    c = ts.Controller(2)
    c.add_level()
    c.add_task(T.Goal(1, (1.0, 1.0)), 1)
    c.step(0.0, np.zeros((2, 2)))
    before = c.task_names
    refused(lambda: c.insert(T.PairAvoidance(0, 1, 0.3), 1, 0.0, policy="early", activation_distance=NAN),
            "activation_distance")
    assert c.task_names == before  # the stack is as it was


def test_activation_distance_against_safety_distance():
    # the early policy switches on at d_a > d_s (d_a <= d_s would switch on only inside d_s or never)
    refused(lambda: pair_controller(activation_distance=0.3), "activation_distance", "> safety_distance")
    refused(lambda: pair_controller(activation_distance=5e-324), "activation_distance")
    pair_controller(activation_distance=0.45)
    c = ts.Controller(2)
    c.add_level()
    c.add_task(T.PairAvoidance(0, 1, 0.3), 1, policy="paper", activation_distance=0.3)  # paper: d_a >= d_s


def test_unset_options_are_the_defaults():
    # None (the default) still means "default": the early margin, no rejoin window
    c = rejoin_controller(None)
    q = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert np.all(np.isfinite(c.step(0.0, q)))
    rejoin_controller(4.0)


@pytest.mark.parametrize("key", ["start", "end"])
def test_window_edge_nan_refused(key):
    c = ts.Controller(1)
    c.add_level()
    refused(lambda: c.add_task(T.Goal(0, (1.0, 1.0)), 1, **cast("dict[str, Any]", {key: NAN})), key, "nan")


# ---------------------------------------------------------------------------
# Tasks over "all" robots need the team to have the kind's minimum
# ---------------------------------------------------------------------------


def test_pair_avoidance_set_over_all_robots_of_one_robot_refused():
    # no pair among one robot: it was accepted, and evaluating it wrote past its Jacobian
    # (heap corruption); run in a subprocess so that a crash is a failure, not a lost run
    import subprocess
    import sys

    code = ("import numpy as np, teamstack as ts\n"
            "from teamstack import _core, errors\n"
            "c = ts.Controller(1); c.add_level()\n"
            "for f in (lambda: c.add_task(_core.PairAvoidanceSet(None, 0.3), 1, barrier=2.0),\n"
            "          lambda: _core.PairAvoidanceSet(None, 0.3).value(np.zeros((1, 2)))):\n"
            "    try:\n"
            "        f(); print('accepted')\n"
            "    except errors.InvalidArgumentError as e:\n"
            "        print('refused', 'at least 2' in str(e))\n")
    import os
    from pathlib import Path

    src = Path(ts.__file__).resolve().parent.parent  # the teamstack under test (checkout or site-packages)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["refused", "True", "refused", "True"], out.stdout


@pytest.mark.parametrize("make", [lambda: T.Variance((1.0, 1.0)), lambda: T.AdjacentDistance(1.0)],
                         ids=["variance", "adjacent_distance"])
def test_all_robots_task_on_a_one_robot_team_refused(make):
    c = ts.Controller(1)
    c.add_level()
    refused(lambda: c.add_task(make(), 1), "robots", "at least 2", "team of 1")
    assert c.task_names == []
    # evaluated on its own over one robot: the same refusal
    refused(lambda: make().value(np.zeros((1, 2))), "at least 2")
    # and an explicit one-robot list, as before
    cls = type(make())
    refused(lambda: cls((1.0, 1.0), robots=[0]) if cls is T.Variance else cls(1.0, robots=[0]), "robots", "2")


def test_all_robots_tasks_on_teams_large_enough():
    # two robots at (0, 0) and (2, 0): variance (1, 0); adjacent distance ½ Σ over the ring's
    # two edges of |d|² = ½ (4 + 4) = 4 (eq. 18 counts the pair twice)
    q = np.array([[0.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(T.Variance((0.0, 0.0)).value(q), [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(T.AdjacentDistance(0.0).value(q), [4.0], atol=1e-15)
    # mean needs one robot
    c = ts.Controller(1)
    c.add_level()
    c.add_task(T.Mean((1.0, 0.0)), 1)
    np.testing.assert_allclose(c.step(0.0, np.zeros((1, 2))), [[1.0, 0.0]], atol=1e-12)


# ---------------------------------------------------------------------------
# Gains
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
def test_tbg_shifted_non_finite_refused(dt):
    refused(lambda: TBG(0.0, 1.0).shifted(dt), "dt")
    refused(lambda: Constant(2.0).shifted(dt), "dt")


def test_tbg_shift_that_empties_or_overflows_the_window_refused():
    refused(lambda: TBG(0.0, 1.0).shifted(1e17), "dt", "window")  # 1e17 + 1 == 1e17
    refused(lambda: TBG(0.0, 1.0).shifted(1.7e308), "dt")
    g = TBG(0.0, 1.0, 0.1, 0.01)
    t = np.linspace(-0.5, 1.5, 41)
    np.testing.assert_allclose(cast(np.ndarray, g.shifted(2.5).alpha(t + 2.5)), cast(np.ndarray, g.alpha(t)),
                               rtol=1e-12)


def test_tbg_window_overflow_refused():
    # tf - t0 = inf: refused (it gave NaN peak_alpha and residual_ratio)
    refused(lambda: TBG(-1e308, 1e308), "tf", "overflow")
    # a window so short that alpha overflows (peak ~ 3.42 / (T delta^(1/3)))
    refused(lambda: TBG(0.0, 1e-310), "tf", "alpha")


def test_tbg_wide_and_narrow_windows_are_finite():
    g = TBG(-1e308, 0.0, 0.0, 0.01)  # T = 1e308 is representable
    assert math.isfinite(g.peak_alpha) and g.residual_ratio == pytest.approx(0.01 / 1.01, rel=1e-15)
    # e(t)/e(t0) where t - t0 overflows: with alpha0 = 0 it is (1 - zeta + delta)/(1 + delta) = delta/(1+delta)
    assert g.error_ratio(1e308) == pytest.approx(0.01 / 1.01, rel=1e-15)
    narrow = TBG(0.0, 1e-300, 0.0, 0.01)
    # peak_alpha scales as 1/T exactly: T * peak is the unit window's peak
    assert narrow.peak_alpha * 1e-300 == pytest.approx(TBG(0.0, 1.0, 0.0, 0.01).peak_alpha, rel=1e-12)


def test_tbg_alpha_near_tf_with_a_tiny_delta():
    # 1 - zeta near tf is as small as delta: computed as 1 - zeta(t) it cancelled to round-off
    # (alpha wrong by orders of magnitude, peak_alpha too). Reference: exact rational arithmetic.
    from fractions import Fraction

    delta = 1e-30
    g = TBG(0.0, 1.0, 0.0, delta)
    for t in (1.0 - 1e-6, 1.0 - 1e-9, 1.0 - 1e-12, 0.5):
        s = Fraction(t)
        zeta = 10 * s**3 - 15 * s**4 + 6 * s**5
        want = float(30 * s**2 * (1 - s) ** 2 / (1 - zeta + Fraction(delta)))
        assert g.alpha(t) == pytest.approx(want, rel=1e-9)
        assert g.error_ratio(t) == pytest.approx(float((1 - zeta + Fraction(delta)) / (1 + Fraction(delta))),
                                                 rel=1e-9)
    # the small-delta limit of the peak, 10 * 5^(-2/3) / (T delta^(1/3)) (docs/design.md#gains)
    assert g.peak_alpha == pytest.approx(10 * 5 ** (-2 / 3) / delta ** (1 / 3), rel=1e-6)


def test_controller_refuses_a_task_whose_error_overflows():
    # finite positions and parameters, but |p - c|^2 - r^2 = -1e400: the task is named
    c = ts.Controller(1)
    c.add_level()
    c.add_task(T.Circle(0, (0.0, 0.0), 1e200, name="huge_circle"), 1)
    with pytest.raises(E.NumericalError) as info:
        c.step(0.0, np.zeros((1, 2)))
    assert "huge_circle" in str(info.value) and "overflow" in str(info.value)


def test_gain_functions_refuse_nan_times():
    g = TBG(0.0, 1.0)
    refused(lambda: g.alpha(NAN), "t", "nan")
    refused(lambda: g.error_ratio(np.array([0.0, NAN])), "t", "nan")
    # ±inf are the limits outside the window
    assert g.alpha(INF) == g.alpha0 and g.zeta(-INF) == 0.0 and g.zeta(INF) == 1.0


# ---------------------------------------------------------------------------
# Paths
# ---------------------------------------------------------------------------


def test_waypoint_times_too_close_refused():
    refused(lambda: ts.Path.waypoints([[0, 0], [1, 1]], [0, 1e-320]), "times", "finite velocity")
    refused(lambda: ts.Path.waypoints([[0, 0], [1, 1]], [-1e308, 1e308]), "times")
    refused(lambda: ts.Path.waypoints([[-1e308, 0], [1e308, 0]], [0, 1]), "waypoints", "overflow")


def test_short_waypoint_intervals_with_proportionate_distances():
    p = ts.Path.waypoints([[0, 0], [1e-300, 2e-300]], [0, 1e-300])
    np.testing.assert_allclose(p.velocity(0.0), [1.0, 2.0], rtol=1e-12)
    still = ts.Path.waypoints([[1, 1], [1, 1]], [0, 1e-320])
    assert np.all(still.velocity(0.0) == 0.0) and np.all(np.isfinite(still.position(5e-321)))


# ---------------------------------------------------------------------------
# Residual norms: scaled (no overflow of the squares)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("a", [1e300, 1e-200, 1.0])
def test_solver_residuals_do_not_overflow(a):
    # two conflicting rows x = a, x = -a: least squares x = 0, residual sqrt(2) a
    J = np.array([[1.0, 0.0], [1.0, 0.0]])
    r = ts.solve_hierarchy([ts.Level(J, np.array([a, -a]))])
    assert np.all(np.isfinite(r.qdot)) and abs(r.qdot[0]) <= 1e-15 * a
    assert r.levels[0].residual == pytest.approx(math.sqrt(2.0) * a, rel=1e-14, abs=0.0)
    # the same as bounds x >= a, x <= -a (active-set path): residual and slack norm
    b = ts.solve_hierarchy([ts.Level(J, lower=[a, -INF], upper=[INF, -a])])
    assert np.all(np.isfinite(b.qdot))
    assert b.levels[0].residual == pytest.approx(math.sqrt(2.0) * a, rel=1e-12, abs=0.0)
    assert b.levels[0].slack_norm == pytest.approx(math.sqrt(2.0) * a, rel=1e-12, abs=0.0)


def test_controller_residuals_and_error_norms_do_not_overflow():
    # robot 0 at the origin with goals at (±1e300, 0) on one level: x' = 0, each row misses by 1e300
    a = 1e300
    c = ts.Controller(1)
    c.add_level()
    c.add_task(T.Goal(0, (a, 0.0), name="east"), 1)
    c.add_task(T.Goal(0, (-a, 0.0), name="west"), 1)
    v = c.step(0.0, np.zeros((1, 2)))
    assert np.all(np.isfinite(v)) and abs(v[0, 0]) <= 1e-15 * a
    assert c.diagnostics.levels[0].residual == pytest.approx(math.sqrt(2.0) * a, rel=1e-14)
    for s in c.status():
        assert s.error_norm == pytest.approx(a, rel=1e-15)
