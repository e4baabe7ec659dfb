"""Bad input raises a teamstack error subclass naming the argument and what was
expected (docs/design.md#errors). Every case runs in-process: a crash in the extension
would kill pytest, which is itself a failure."""

from __future__ import annotations

import numpy as np
import pytest

import teamstack as ts
from teamstack import errors as E
from teamstack import tasks as T

NAN = float("nan")
INF = float("inf")
Q3 = np.array([[0.0, 0.0], [1.0, 0.5], [-0.5, 2.0]])


def good_custom(**kw):
    return T.Custom(1, lambda q, t: [q[0, 0]], lambda q, t: np.eye(1, q.size), **kw)


def level(J, r, d=0.0):
    return ts.Level(J, r, damping=d)


# (id, callable, expected error class, substrings that must appear in the message)
CASES = [
    # --- configuration q --------------------------------------------------
    ("q_3x3", lambda: T.Goal(0, (0, 0)).value(np.zeros((3, 3))), E.ShapeError, ["q", "expected", "(3, 3)"]),
    ("q_len5", lambda: T.Goal(0, (0, 0)).value(np.zeros(5)), E.ShapeError, ["q", "expected", "(5,)"]),
    ("q_3d", lambda: T.Mean((0, 0)).jacobian(np.zeros((2, 2, 2))), E.ShapeError, ["q", "expected"]),
    ("q_empty", lambda: T.Mean((0, 0)).value(np.zeros((0, 2))), E.ShapeError, ["q", "expected"]),
    ("q_nan", lambda: T.Goal(0, (0, 0)).value([[NAN, 0.0]]), E.InvalidArgumentError, ["q", "finite"]),
    ("q_inf_jac", lambda: T.Circle(0, (0, 0), 1.0).jacobian([[0.0, INF]]), E.InvalidArgumentError, ["q", "finite"]),
    ("q_nan_dt", lambda: T.Obstacle(1, (0, 0), 0.1).time_derivative([0.0, 0.0, NAN, 1.0]), E.InvalidArgumentError, ["q", "finite"]),
    ("q_text", lambda: T.Goal(0, (0, 0)).value("abc"), E.TeamstackError, ["q", "expected"]),
    ("t_nan", lambda: T.Goal(0, (0, 0)).value(Q3, NAN), E.InvalidArgumentError, ["t", "finite"]),
    # --- levels -------------------------------------------------------------
    ("jacobian_1d", lambda: level(np.ones(3), [1.0]), E.ShapeError, ["jacobian", "expected", "2-D"]),
    ("jacobian_3d", lambda: level(np.ones((1, 2, 2)), [1.0]), E.ShapeError, ["jacobian", "expected"]),
    ("jacobian_nan", lambda: level([[1.0, NAN]], [1.0]), E.InvalidArgumentError, ["jacobian", "finite"]),
    ("jacobian_inf", lambda: level([[1.0, 0.0], [INF, 0.0]], [1.0, 2.0]), E.InvalidArgumentError, ["jacobian", "finite"]),
    ("rate_short", lambda: level(np.eye(3), [1.0, 2.0]), E.ShapeError, ["rate", "expected", "3", "2"]),
    ("rate_long", lambda: level(np.eye(2), [1.0, 2.0, 3.0]), E.ShapeError, ["rate", "expected"]),
    ("rate_2d", lambda: level(np.eye(2), [[1.0, 2.0]]), E.ShapeError, ["rate", "expected"]),
    ("rate_nan", lambda: level(np.eye(2), [1.0, NAN]), E.InvalidArgumentError, ["rate", "finite"]),
    ("rate_inf", lambda: level(np.eye(2), [-INF, 0.0]), E.InvalidArgumentError, ["rate", "finite"]),
    ("damping_negative", lambda: level(np.eye(2), [1.0, 2.0], -0.1), E.InvalidArgumentError, ["damping", "expected", ">= 0"]),
    ("damping_nan", lambda: level(np.eye(2), [1.0, 2.0], NAN), E.InvalidArgumentError, ["damping", "expected"]),
    (
        "columns_mismatch",
        lambda: ts.solve_hierarchy([level(np.eye(2, 4), [0.0, 0.0]), level(np.eye(1, 3), [0.0])]),
        E.ShapeError,
        ["levels[1]", "jacobian", "expected 4 columns", "3"],
    ),
    ("no_levels", lambda: ts.solve_hierarchy([]), E.InvalidArgumentError, ["levels", "expected", "at least one"]),
    ("zero_columns", lambda: ts.solve_hierarchy([level(np.zeros((0, 0)), [])]), E.ShapeError, ["jacobian", "expected"]),
    (
        "rank_tolerance_negative",
        lambda: ts.solve_hierarchy([level(np.eye(2), [0.0, 0.0])], rank_tolerance=-1.0),
        E.InvalidArgumentError,
        ["rank_tolerance", "expected"],
    ),
    (
        "absolute_tolerance_nan",
        lambda: ts.solve_hierarchy([level(np.eye(2), [0.0, 0.0])], absolute_tolerance=NAN),
        E.InvalidArgumentError,
        ["absolute_tolerance", "expected"],
    ),
    # --- targets and task parameters -------------------------------------------
    ("goal_target_nan", lambda: T.Goal(0, (NAN, 0.0)), E.InvalidArgumentError, ["target", "finite"]),
    ("goal_target_shape", lambda: T.Goal(0, (1.0, 2.0, 3.0)), E.ShapeError, ["target", "expected"]),
    ("mean_target_inf", lambda: T.Mean((0.0, INF)), E.InvalidArgumentError, ["target", "finite"]),
    ("variance_target_nan", lambda: T.Variance((NAN, 1.0)), E.InvalidArgumentError, ["target", "finite"]),
    ("adjacent_target_nan", lambda: T.AdjacentDistance(NAN), E.InvalidArgumentError, ["target", "finite"]),
    ("circle_center_nan", lambda: T.Circle(0, (0.0, NAN), 1.0), E.InvalidArgumentError, ["center", "finite"]),
    ("circle_radius_zero", lambda: T.Circle(0, (0.0, 0.0), 0.0), E.InvalidArgumentError, ["radius", "expected", "> 0"]),
    ("circle_radius_nan", lambda: T.Circle(0, (0.0, 0.0), NAN), E.InvalidArgumentError, ["radius", "expected"]),
    ("obstacle_nan", lambda: T.Obstacle(0, (INF, 0.0), 0.2), E.InvalidArgumentError, ["obstacle", "finite"]),
    ("obstacle_safety_negative", lambda: T.Obstacle(0, (0.0, 0.0), -0.2), E.InvalidArgumentError, ["safety_distance", "expected"]),
    ("pair_safety_nan", lambda: T.PairAvoidance(0, 1, NAN), E.InvalidArgumentError, ["safety_distance", "expected"]),
    ("path_fixed_nan", lambda: ts.Path.fixed((NAN, 0.0)), E.InvalidArgumentError, ["position", "finite"]),
    ("path_velocity_nan", lambda: ts.Path.constant_velocity((0.0, 0.0), (0.0, NAN)), E.InvalidArgumentError, ["velocity", "finite"]),
    ("path_t0_nan", lambda: ts.Path.constant_velocity((0.0, 0.0), (0.0, 1.0), t0=NAN), E.InvalidArgumentError, ["t0", "finite"]),
    ("waypoints_nan", lambda: ts.Path.waypoints([[0.0, 0.0], [NAN, 1.0]], [0.0, 1.0]), E.InvalidArgumentError, ["waypoints", "finite"]),
    ("waypoints_times_order", lambda: ts.Path.waypoints([[0.0, 0.0], [1.0, 1.0]], [1.0, 1.0]), E.InvalidArgumentError, ["times", "increasing"]),
    ("waypoints_times_count", lambda: ts.Path.waypoints([[0.0, 0.0], [1.0, 1.0]], [0.0]), E.ShapeError, ["times", "expected"]),
    ("waypoints_shape", lambda: ts.Path.waypoints([[0.0, 0.0, 0.0]], [0.0]), E.ShapeError, ["points", "expected"]),
    ("polygon_radius", lambda: T.regular_polygon_variance(-1.0), E.InvalidArgumentError, ["radius", "expected"]),
    ("polygon_count", lambda: T.regular_polygon_adjacent_distance(1, 1.0), E.InvalidArgumentError, ["num_robots", "expected"]),
    # --- gains ----------------------------------------------------------------
    ("tbg_tf_equal", lambda: ts.gains.TBG(1.0, 1.0), E.InvalidArgumentError, ["tf", "expected", "t0"]),
    ("tbg_tf_before", lambda: ts.gains.TBG(2.0, 1.0), E.InvalidArgumentError, ["tf", "expected"]),
    ("tbg_delta_zero", lambda: ts.gains.TBG(0.0, 1.0, delta=0.0), E.InvalidArgumentError, ["delta", "expected", "> 0"]),
    ("tbg_delta_negative", lambda: ts.gains.TBG(0.0, 1.0, delta=-1e-3), E.InvalidArgumentError, ["delta", "expected"]),
    ("tbg_alpha0_negative", lambda: ts.gains.TBG(0.0, 1.0, alpha0=-1.0), E.InvalidArgumentError, ["alpha0", "expected"]),
    ("tbg_t0_nan", lambda: ts.gains.TBG(NAN, 1.0), E.InvalidArgumentError, ["t0", "expected"]),
    ("constant_zero", lambda: ts.gains.Constant(0.0), E.InvalidArgumentError, ["alpha", "expected"]),
    # --- robot indices ---------------------------------------------------------
    ("goal_robot_out_of_range", lambda: T.Goal(5, (0, 0)).value(Q3), E.RobotIndexError, ["robot", "5", "3 robots", "valid"]),
    ("circle_robot_out_of_range_jac", lambda: T.Circle(3, (0, 0), 1.0).jacobian(Q3), E.RobotIndexError, ["robot", "3"]),
    ("obstacle_robot_out_of_range_dt", lambda: T.Obstacle(4, (0, 0), 0.1).time_derivative(Q3), E.RobotIndexError, ["robot", "4"]),
    ("pair_robot_out_of_range", lambda: T.PairAvoidance(0, 3, 0.1).value(Q3), E.RobotIndexError, ["robot", "3"]),
    ("mean_subset_out_of_range", lambda: T.Mean((0, 0), robots=[0, 7]).value(Q3), E.RobotIndexError, ["robot", "7"]),
    ("variance_subset_out_of_range", lambda: T.Variance((1, 1), robots=[2, 3]).jacobian(Q3), E.RobotIndexError, ["robot", "3"]),
    ("adjacent_subset_out_of_range", lambda: T.AdjacentDistance(1.0, robots=[0, 1, 9]).value(Q3), E.RobotIndexError, ["robot", "9"]),
    ("custom_subset_out_of_range", lambda: good_custom(robots=[0, 4]).value(Q3), E.RobotIndexError, ["robot", "4"]),
    ("goal_robot_negative", lambda: T.Goal(-1, (0, 0)), E.RobotIndexError, ["robot", "-1", ">= 0"]),
    ("circle_robot_negative", lambda: T.Circle(-2, (0, 0), 1.0), E.RobotIndexError, ["robot", "-2"]),
    ("obstacle_robot_negative", lambda: T.Obstacle(-1, (0, 0), 0.1), E.RobotIndexError, ["robot", "-1"]),
    ("pair_robot_negative", lambda: T.PairAvoidance(0, -1, 0.1), E.RobotIndexError, ["robot", "-1"]),
    ("mean_robot_negative", lambda: T.Mean((0, 0), robots=[0, -1]), E.RobotIndexError, ["robot", "-1"]),
    ("variance_robot_negative", lambda: T.Variance((1, 1), robots=[-3, 0]), E.RobotIndexError, ["robot", "-3"]),
    ("adjacent_robot_negative", lambda: T.AdjacentDistance(1.0, robots=[1, 2, -1]), E.RobotIndexError, ["robot", "-1"]),
    ("custom_robot_negative", lambda: good_custom(robots=[-1]), E.RobotIndexError, ["robot", "-1"]),
    ("pair_same_robot", lambda: T.PairAvoidance(2, 2, 0.1), E.InvalidArgumentError, ["robot", "2"]),
    ("mean_duplicate_robot", lambda: T.Mean((0, 0), robots=[1, 1]), E.InvalidArgumentError, ["robot", "1", "twice"]),
    ("variance_one_robot", lambda: T.Variance((1, 1), robots=[1]), E.InvalidArgumentError, ["robots", "expected", "2"]),
    ("adjacent_one_robot", lambda: T.AdjacentDistance(1.0, robots=[0]), E.InvalidArgumentError, ["robots", "expected", "2"]),
    ("mean_empty_subset", lambda: T.Mean((0, 0), robots=[]), E.InvalidArgumentError, ["robots", "expected", "non-empty"]),
    ("variance_empty_subset", lambda: T.Variance((1, 1), robots=[]), E.InvalidArgumentError, ["robots", "expected"]),
    ("adjacent_empty_subset", lambda: T.AdjacentDistance(1.0, robots=[]), E.InvalidArgumentError, ["robots", "expected"]),
    ("custom_empty_subset", lambda: good_custom(robots=[]), E.InvalidArgumentError, ["robots", "expected"]),
    # --- custom tasks ----------------------------------------------------------
    ("custom_dim_zero", lambda: T.Custom(0, lambda q, t: [], lambda q, t: np.zeros((0, q.size))), E.InvalidArgumentError, ["dim", "expected"]),
    ("custom_value_not_callable", lambda: T.Custom(1, 3.0, lambda q, t: np.zeros((1, q.size))), E.InvalidArgumentError, ["value", "callable"]),  # type: ignore[arg-type]
    ("custom_jacobian_not_callable", lambda: T.Custom(1, lambda q, t: [0.0], None), E.InvalidArgumentError, ["jacobian", "callable"]),  # type: ignore[arg-type]
    (
        "custom_time_derivative_not_callable",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.zeros((1, q.size)), time_derivative=5),  # type: ignore[arg-type]
        E.InvalidArgumentError,
        ["time_derivative", "callable"],
    ),
    (
        "custom_jacobian_3d",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.zeros((1, q.size, 1))).jacobian(Q3),
        E.ShapeError,
        ["jacobian", "expected"],
    ),
    (
        "custom_value_wrong_size",
        lambda: T.Custom(2, lambda q, t: [0.0, 1.0, 2.0], lambda q, t: np.zeros((2, q.size)), name="bad").value(Q3),
        E.ShapeError,
        ["bad", "value", "3", "expected 2"],
    ),
    (
        "custom_jacobian_wrong_shape",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.zeros((1, q.size + 1))).jacobian(Q3),
        E.ShapeError,
        ["jacobian", "expected (1, 6)"],
    ),
    (
        "custom_jacobian_wrong_rows_on_value",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.zeros((2, q.size))).value(Q3),
        E.ShapeError,
        ["jacobian", "expected"],
    ),
    (
        "custom_time_derivative_wrong_size",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.zeros((1, q.size)), time_derivative=lambda q, t: [1.0, 2.0]).time_derivative(Q3),
        E.ShapeError,
        ["time_derivative", "expected 1"],
    ),
    (
        "custom_value_nan",
        lambda: T.Custom(1, lambda q, t: [NAN], lambda q, t: np.zeros((1, q.size))).value(Q3),
        E.InvalidArgumentError,
        ["value", "finite"],
    ),
    (
        "custom_jacobian_inf",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.full((1, q.size), INF)).jacobian(Q3),
        E.InvalidArgumentError,
        ["jacobian", "finite"],
    ),
    (
        "custom_time_derivative_nan",
        lambda: T.Custom(1, lambda q, t: [0.0], lambda q, t: np.zeros((1, q.size)), time_derivative=lambda q, t: [NAN]).time_derivative(Q3),
        E.InvalidArgumentError,
        ["time_derivative", "finite"],
    ),
]


@pytest.mark.parametrize("make, cls, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_raises_named_error(make, cls, words):
    with pytest.raises(ts.TeamstackError) as info:
        make()
    err = info.value
    assert isinstance(err, cls), f"{type(err).__name__}: {err}"
    assert type(err).__module__ == "teamstack.errors"
    msg = str(err)
    for w in words:
        assert w in msg, f"{w!r} not in message {msg!r}"
    if isinstance(err, E.InvalidArgumentError):
        assert isinstance(err, ValueError)
    if isinstance(err, E.RobotIndexError):
        assert isinstance(err, IndexError)


def test_case_ids_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


def test_error_hierarchy():
    for cls in (
        E.InvalidArgumentError,
        E.ShapeError,
        E.RobotIndexError,
        E.UnknownTaskError,
        E.TransitionLimitError,
        E.NumericalError,
        E.ScenarioError,
    ):
        assert issubclass(cls, ts.TeamstackError)
    assert issubclass(E.ShapeError, E.InvalidArgumentError)
    assert ts.TeamstackError is E.TeamstackError


def test_custom_errors_inside_a_hierarchy_build_do_not_crash():
    """A broken custom task raises a teamstack error every time, and the library keeps
    working afterwards (no corrupted state, no crash)."""
    bad = T.Custom(2, lambda q, t: [0.0], lambda q, t: np.zeros((2, q.size)))
    for _ in range(50):
        with pytest.raises(E.ShapeError):
            bad.value(Q3)
        with pytest.raises(E.ShapeError):
            bad.jacobian(Q3)
    good = T.Goal(1, (0.0, 0.0))
    sol = ts.solve_hierarchy([ts.Level(good.jacobian(Q3), -good.value(Q3))])
    np.testing.assert_allclose(sol.qdot, [0, 0, -1.0, -0.5, 0, 0], atol=1e-14)


def test_python_exception_in_custom_callable_propagates():
    def boom(q, t):
        raise RuntimeError("user bug")

    task = T.Custom(1, boom, lambda q, t: np.zeros((1, q.size)))
    with pytest.raises(RuntimeError, match="user bug"):
        task.value(Q3)


def test_out_of_range_message_lists_valid_range():
    with pytest.raises(E.RobotIndexError) as info:
        T.Goal(2, (0, 0), name="reach").jacobian(np.zeros((2, 2)))
    msg = str(info.value)
    assert "reach" in msg and "2" in msg and "0..1" in msg


def test_none_for_an_array_argument_names_it():
    for call, name in [
        (lambda: ts.Level(None, [1.0]), "jacobian"),
        (lambda: ts.Level([[1.0, 0.0]], None), "rate"),
        (lambda: ts.tasks.Goal(0, None), "target"),
        (lambda: ts.tasks.Circle(0, None, 1.0), "center"),
        (lambda: ts.tasks.Goal(0, (0, 0)).value(None), "q"),
        (lambda: ts.Controller(1).step(0.0, None), "positions"),
    ]:
        with pytest.raises(ts.InvalidArgumentError, match=name):
            call()
