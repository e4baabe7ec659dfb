"""Task functions (docs/design.md#tasks): values against closed forms written here,
analytic Jacobians and time derivatives against central finite differences,
sparsity, q-shape handling, singular configurations and user (Custom) tasks.

Every expected number is computed in this file with numpy, independently of
teamstack (moving references are evaluated by our own path model, not by
``Path.position``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import teamstack as ts
from teamstack import tasks as T

H = 1e-6  # finite-difference step [m] / [s]
FD_TOL = 1e-6  # relative/absolute tolerance of the finite-difference checks
N_CONFIGS = 24  # random configurations per task kind (>= 20)


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def random_subset(rng, n, k_min):
    """All robots (robots=None) or a random subset of at least k_min, in random order:
    returns (the robots argument, the robot indices involved)."""
    if rng.random() < 0.4:
        return None, list(range(n))
    k = int(rng.integers(k_min, n + 1))
    involved = [int(x) for x in rng.choice(n, k, replace=False)]
    return involved, involved


def close(a, b, tol):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return bool(np.all(np.abs(a - b) <= tol * (1.0 + np.abs(b))))


def fd_jacobian(task, q, t, h=H):
    """Central differences of task.value with respect to the flat q (2N,)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    cols = []
    for j in range(q.size):
        qp = q.copy()
        qm = q.copy()
        qp[j] += h
        qm[j] -= h
        cols.append((task.value(qp, t) - task.value(qm, t)) / (2 * h))
    return np.stack(cols, axis=1)


def fd_time(task, q, t, h=H):
    return (task.value(q, t + h) - task.value(q, t - h)) / (2 * h)


class RefPath:
    """Our own model of a reference point: fixed, constant velocity or waypoints."""

    def __init__(self, kind, rng):
        self.kind = kind
        if kind == "fixed":
            self.p = rng.uniform(-3, 3, 2)
            self.path = ts.Path.fixed(self.p)
            self.breaks = np.array([])
        elif kind == "velocity":
            self.p = rng.uniform(-3, 3, 2)
            self.v = rng.uniform(-1, 1, 2)
            self.t0 = rng.uniform(-1, 1)
            self.path = ts.Path.constant_velocity(self.p, self.v, t0=self.t0)
            self.breaks = np.array([])
        else:  # waypoints
            k = int(rng.integers(2, 5))
            self.points = rng.uniform(-3, 3, (k, 2))
            self.times = np.sort(rng.uniform(0.0, 6.0, k)) + np.arange(k) * 0.05
            self.path = ts.Path.waypoints(self.points, self.times)
            self.breaks = self.times

    def position(self, t):
        if self.kind == "fixed":
            return self.p
        if self.kind == "velocity":
            return self.p + self.v * (t - self.t0)
        return np.array(
            [np.interp(t, self.times, self.points[:, 0]), np.interp(t, self.times, self.points[:, 1])]
        )

    def is_static(self):
        return self.kind == "fixed"


PATH_KINDS = ["fixed", "velocity", "waypoints"]


def random_time(rng, breaks):
    """A time in [-0.5, 6.5] s at least 1e-3 s from any waypoint time."""
    while True:
        t = rng.uniform(-0.5, 6.5)
        if breaks.size == 0 or np.min(np.abs(breaks - t)) > 1e-3:
            return float(t)


def random_team(rng, n, min_sep=0.2):
    """n positions in [-3, 3]^2, pairwise at least min_sep apart."""
    while True:
        q = rng.uniform(-3, 3, (n, 2))
        if n == 1:
            return q
        d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=2) + np.eye(n) * 1e9
        if d.min() >= min_sep:
            return q


def cyclic_half_sum(points):
    """½ Σ_i ‖p_i − p_{i−1}‖² over the cyclic sequence (eq. 18)."""
    p = np.asarray(points)
    return 0.5 * float(np.sum((p - np.roll(p, 1, axis=0)) ** 2))


def regular_polygon(n, radius, center=(0.0, 0.0), phase=0.0):
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(center) + radius * np.stack([np.cos(a), np.sin(a)], axis=1)


# ---------------------------------------------------------------------------
# random task cases: (task, robots it involves, closed-form value(q, t))
# ---------------------------------------------------------------------------


def make_case(kind, rng, n):
    """Return (task, involved robot indices, expected_value(q, t), breaks, q, t)."""
    task: T.Task
    q = random_team(rng, n)
    path = RefPath(PATH_KINDS[int(rng.integers(3))], rng)
    breaks = path.breaks
    if kind == "circle":
        i = int(rng.integers(n))
        r = float(rng.uniform(0.2, 2.0))
        task = T.Circle(i, path.path, r)

        def expected(q, t):
            d = q[i] - path.position(t)
            return np.array([0.5 * d @ d - 0.5 * r * r])

        involved = [i]
    elif kind == "obstacle":
        i = int(rng.integers(n))
        ds = float(rng.uniform(0.0, 1.0))
        task = T.Obstacle(i, path.path, ds)

        def expected(q, t):
            return np.array([np.linalg.norm(q[i] - path.position(t)) - ds])

        involved = [i]
    elif kind == "pair":
        i, j = (int(x) for x in rng.choice(n, 2, replace=False))
        ds = float(rng.uniform(0.0, 1.0))
        task = T.PairAvoidance(i, j, ds)
        breaks = np.array([])

        def expected(q, t):
            return np.array([np.linalg.norm(q[i] - q[j]) - ds])

        involved = [i, j]
    elif kind == "goal":
        i = int(rng.integers(n))
        task = T.Goal(i, path.path)

        def expected(q, t):
            return q[i] - path.position(t)

        involved = [i]
    elif kind == "mean":
        sub, involved = random_subset(rng, n, 1)
        task = T.Mean(path.path, robots=sub)

        def expected(q, t):
            return q[involved].mean(axis=0) - path.position(t)

    elif kind == "variance":
        target = rng.uniform(0, 2, 2)
        breaks = np.array([])
        sub, involved = random_subset(rng, n, 2)
        task = T.Variance(target, robots=sub)

        def expected(q, t):
            p = q[involved]
            m = p.mean(axis=0)
            return np.mean((p - m) ** 2, axis=0) - target

    elif kind == "adjacent":
        target = float(rng.uniform(0, 5))
        breaks = np.array([])
        sub, involved = random_subset(rng, n, 2)  # random cyclic order
        task = T.AdjacentDistance(target, robots=sub)

        def expected(q, t):
            return np.array([cyclic_half_sum(q[involved]) - target])

    else:  # pragma: no cover
        raise AssertionError(kind)
    t = random_time(rng, breaks)
    if kind == "obstacle":
        # keep the robot away from the singular point for the finite differences
        while np.linalg.norm(q[involved[0]] - path.position(t)) < 0.2:
            q = random_team(rng, n)
    return task, involved, expected, q, t


KINDS = {
    "circle": 1,
    "obstacle": 1,
    "pair": 2,
    "goal": 1,
    "mean": 1,
    "variance": 2,
    "adjacent": 2,
}
DIMS = {"circle": 1, "obstacle": 1, "pair": 1, "goal": 2, "mean": 2, "variance": 2, "adjacent": 1}


def cases(kind, seed):
    rng = np.random.default_rng(seed)
    nmin = KINDS[kind]
    out = []
    for c in range(N_CONFIGS):
        n = nmin + c % (8 - nmin)  # cycles through N = nmin..7
        out.append(make_case(kind, rng, n))
    return out


@pytest.mark.parametrize("kind", list(KINDS))
def test_value_matches_closed_form(kind):
    for task, _involved, expected, q, t in cases(kind, 1000 + list(KINDS).index(kind)):
        v = task.value(q, t)
        assert v.shape == (DIMS[kind],)
        assert task.dim == DIMS[kind]
        assert close(v, expected(q, t), 1e-12), (kind, v, expected(q, t))


@pytest.mark.parametrize("kind", list(KINDS))
def test_jacobian_matches_finite_differences(kind):
    for task, _involved, _expected, q, t in cases(kind, 2000 + list(KINDS).index(kind)):
        J = task.jacobian(q, t)
        n = q.shape[0]
        assert J.shape == (DIMS[kind], 2 * n)
        Jfd = fd_jacobian(task, q, t)
        assert close(J, Jfd, FD_TOL), (kind, n, J, Jfd)


@pytest.mark.parametrize("kind", list(KINDS))
def test_jacobian_zero_outside_task_robots(kind):
    for task, involved, _expected, q, t in cases(kind, 3000 + list(KINDS).index(kind)):
        n = q.shape[0]
        J = task.jacobian(q, t)
        outside = [c for r in range(n) if r not in involved for c in (2 * r, 2 * r + 1)]
        assert np.all(J[:, outside] == 0.0), (kind, involved, J)
        # and the task's robots are reported
        if task.robots is not None:
            assert list(task.robots) == list(involved)


@pytest.mark.parametrize("kind", list(KINDS))
def test_time_derivative_matches_finite_differences(kind):
    moving_seen = 0
    for task, _involved, _expected, q, t in cases(kind, 4000 + list(KINDS).index(kind)):
        et = task.time_derivative(q, t)
        assert et.shape == (DIMS[kind],)
        etfd = fd_time(task, q, t)
        assert close(et, etfd, FD_TOL), (kind, t, et, etfd)
        if np.any(np.abs(etfd) > 1e-3):
            moving_seen += 1
    if kind in ("circle", "obstacle", "goal", "mean"):
        assert moving_seen >= 5, "the random cases must include moving references"
    else:
        assert moving_seen == 0


@pytest.mark.parametrize("kind", list(KINDS))
def test_both_q_shapes_agree(kind):
    for task, _involved, _expected, q, t in cases(kind, 5000 + list(KINDS).index(kind)):
        flat = q.reshape(-1)
        fortran = np.asfortranarray(q)
        strided = np.repeat(q, 2, axis=0)[::2]  # non-contiguous view of the same values
        for other in (flat, fortran, strided, q.tolist()):
            np.testing.assert_array_equal(task.value(q, t), task.value(other, t))
            np.testing.assert_array_equal(task.jacobian(q, t), task.jacobian(other, t))
            np.testing.assert_array_equal(task.time_derivative(q, t), task.time_derivative(other, t))


def test_moving_references_explicit_rates():
    """∂e/∂t of the moving references against closed forms (docs/design.md#tasks)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = random_team(rng, 3)
        p0 = rng.uniform(-2, 2, 2)
        v = rng.uniform(-1, 1, 2)
        t = float(rng.uniform(0, 4))
        path = ts.Path.constant_velocity(p0, v)
        c = p0 + v * t
        np.testing.assert_allclose(T.Goal(1, path).time_derivative(q, t), -v, atol=1e-14)
        np.testing.assert_allclose(T.Mean(path).time_derivative(q, t), -v, atol=1e-14)
        np.testing.assert_allclose(
            T.Circle(2, path, 0.5).time_derivative(q, t), [-(q[2] - c) @ v], rtol=1e-12, atol=1e-12
        )
        u = (q[0] - c) / np.linalg.norm(q[0] - c)
        np.testing.assert_allclose(
            T.Obstacle(0, path, 0.3).time_derivative(q, t), [-u @ v], rtol=1e-12, atol=1e-12
        )
        # a fixed reference has no explicit time dependence
        for task in (T.Goal(1, p0), T.Mean(p0), T.Circle(2, p0, 0.5), T.Obstacle(0, p0, 0.3)):
            np.testing.assert_array_equal(task.time_derivative(q, t), np.zeros(task.dim))


# ---------------------------------------------------------------------------
# closed forms of the formation targets
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8])
def test_regular_polygon_variance_and_adjacent_distance(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        R = float(rng.uniform(0.1, 3.0))
        q = regular_polygon(n, R, center=rng.uniform(-2, 2, 2), phase=rng.uniform(0, 2 * np.pi))
        var = T.Variance((0.0, 0.0)).value(q)
        np.testing.assert_allclose(var, [R * R / 2, R * R / 2], rtol=1e-12)
        adj = T.AdjacentDistance(0.0).value(q)
        np.testing.assert_allclose(adj, [2 * n * R * R * math.sin(math.pi / n) ** 2], rtol=1e-12)
        # helper closed forms
        np.testing.assert_allclose(T.regular_polygon_variance(R), [R * R / 2, R * R / 2], rtol=1e-14)
        np.testing.assert_allclose(
            T.regular_polygon_adjacent_distance(n, R), 2 * n * R * R * math.sin(math.pi / n) ** 2, rtol=1e-14
        )
        # the formation is a zero of the tasks built from the helpers
        np.testing.assert_allclose(T.Variance(T.regular_polygon_variance(R)).value(q), [0, 0], atol=1e-12)
        np.testing.assert_allclose(
            T.AdjacentDistance(T.regular_polygon_adjacent_distance(n, R)).value(q), [0], atol=1e-12
        )


def test_hexagon_values():
    R = 1.7
    q = regular_polygon(6, R, center=(0.3, -0.4), phase=0.1)
    np.testing.assert_allclose(T.Variance((0, 0)).value(q), [R**2 / 2, R**2 / 2], rtol=1e-12)
    np.testing.assert_allclose(T.AdjacentDistance(0.0).value(q), [3 * R**2], rtol=1e-12)
    np.testing.assert_allclose(T.regular_polygon_adjacent_distance(6, R), 3 * R**2, rtol=1e-14)


def test_two_robot_adjacent_distance_is_squared_distance():
    """Eq. (18) with N = 2: ½‖q1−q2‖² + ½‖q2−q1‖² = ‖q1−q2‖²."""
    rng = np.random.default_rng(18)
    for _ in range(20):
        q = rng.uniform(-3, 3, (2, 2))
        d2 = float(np.sum((q[0] - q[1]) ** 2))
        np.testing.assert_allclose(T.AdjacentDistance(0.0).value(q), [d2], rtol=1e-12)
        np.testing.assert_allclose(T.AdjacentDistance(0.0).jacobian(q), [np.r_[2 * (q[0] - q[1]), 2 * (q[1] - q[0])]],
                                   rtol=1e-12)
        # the same on a two-robot subset of a bigger team
        big = rng.uniform(-3, 3, (5, 2))
        i, j = 3, 1
        task = T.AdjacentDistance(0.25, robots=[i, j])
        np.testing.assert_allclose(task.value(big), [np.sum((big[i] - big[j]) ** 2) - 0.25], rtol=1e-12)
        # N=2 regular polygon = diameter: 4 R²
        R = float(rng.uniform(0.1, 2))
        np.testing.assert_allclose(T.regular_polygon_adjacent_distance(2, R), 4 * R * R, rtol=1e-14)


def test_adjacent_distance_subset_follows_given_cyclic_order():
    rng = np.random.default_rng(99)
    order = [4, 1, 3, 0]
    for _ in range(20):
        q = random_team(rng, 6)
        task = T.AdjacentDistance(0.5, robots=order)
        expected = cyclic_half_sum(q[order]) - 0.5
        np.testing.assert_allclose(task.value(q), [expected], rtol=1e-12)
        sorted_value = T.AdjacentDistance(0.5, robots=sorted(order)).value(q)[0]
        # a different cyclic order is a different polygon: generically a different value
        assert abs(sorted_value - expected) > 1e-6
        J = task.jacobian(q)
        assert close(J, fd_jacobian(task, q, 0.0), FD_TOL)
        # independent analytic gradient, cyclic in the given order
        Jexp = np.zeros((1, 12))
        k = len(order)
        for j, r in enumerate(order):
            prev, nxt = order[(j - 1) % k], order[(j + 1) % k]
            Jexp[0, 2 * r : 2 * r + 2] = 2 * q[r] - q[prev] - q[nxt]
        np.testing.assert_allclose(J, Jexp, rtol=1e-12, atol=1e-12)
        assert np.all(J[:, [4, 5, 10, 11]] == 0.0)  # robots 2 and 5 are not in the task


def test_global_task_jacobian_closed_forms():
    rng = np.random.default_rng(1516)
    for n in range(2, 8):
        q = random_team(rng, n)
        m = q.mean(axis=0)
        Jm = T.Mean((0, 0)).jacobian(q)
        np.testing.assert_allclose(Jm, np.tile(np.eye(2) / n, (1, n)), rtol=1e-15)
        Jv = T.Variance((0, 0)).jacobian(q)
        Jv_exp = np.zeros((2, 2 * n))
        for i in range(n):
            Jv_exp[0, 2 * i] = 2.0 / n * (q[i, 0] - m[0])
            Jv_exp[1, 2 * i + 1] = 2.0 / n * (q[i, 1] - m[1])
        np.testing.assert_allclose(Jv, Jv_exp, rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------------------
# singular configurations
# ---------------------------------------------------------------------------


def test_robot_exactly_on_obstacle_is_finite_with_unit_row():
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = random_team(rng, 3)
        ds = float(rng.uniform(0, 1))
        on = q[1].copy()
        for obstacle, t in ((on, 0.0), (ts.Path.constant_velocity(on - 2 * np.array([0.3, -0.1]), [0.3, -0.1]), 2.0)):
            task = T.Obstacle(1, obstacle, ds)
            v = task.value(q, t)
            J = task.jacobian(q, t)
            et = task.time_derivative(q, t)
            assert np.all(np.isfinite(v)) and np.all(np.isfinite(J)) and np.all(np.isfinite(et))
            np.testing.assert_allclose(v, [-ds], atol=1e-12)
            assert np.linalg.norm(J[0]) == pytest.approx(1.0, abs=1e-12)
            assert np.all(J[0, [0, 1, 4, 5]] == 0.0)
            # deterministic
            np.testing.assert_array_equal(J, task.jacobian(q.copy(), t))


def test_coincident_pair_is_finite_with_unit_blocks():
    q = np.array([[0.5, -0.2], [1.0, 1.0], [0.5, -0.2]])
    task = T.PairAvoidance(0, 2, 0.4)
    v = task.value(q)
    J = task.jacobian(q)
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(J))
    np.testing.assert_allclose(v, [-0.4], atol=1e-15)
    assert np.linalg.norm(J[0, 0:2]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(J[0, 4:6], -J[0, 0:2])
    np.testing.assert_array_equal(J[0, 2:4], [0.0, 0.0])
    # and usable in a hierarchy (no NaN in the solution)
    sol = ts.solve_hierarchy([ts.Level(J, [0.1])])
    assert np.all(np.isfinite(sol.qdot))
    np.testing.assert_allclose(J @ sol.qdot, [0.1], atol=1e-12)


def test_all_robots_coincident_global_tasks_are_finite():
    q = np.tile([0.3, 0.7], (4, 1))
    for task in (T.Variance((0.2, 0.2)), T.AdjacentDistance(1.0), T.Mean((0, 0))):
        v, J = task.value(q), task.jacobian(q)
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(J))
    np.testing.assert_allclose(T.Variance((0.2, 0.2)).value(q), [-0.2, -0.2], atol=1e-15)
    np.testing.assert_allclose(T.AdjacentDistance(1.0).value(q), [-1.0], atol=1e-15)
    np.testing.assert_array_equal(T.Variance((0.2, 0.2)).jacobian(q), np.zeros((2, 8)))


# ---------------------------------------------------------------------------
# Custom tasks
# ---------------------------------------------------------------------------


def custom_variance(target, robots):
    idx = list(robots)

    def value(q, t):
        p = q[idx]
        return np.mean((p - p.mean(axis=0)) ** 2, axis=0) - target

    def jacobian(q, t):
        p = q[idx]
        m = p.mean(axis=0)
        J = np.zeros((2, q.size))
        for r in idx:
            J[0, 2 * r] = 2.0 / len(idx) * (q[r, 0] - m[0])
            J[1, 2 * r + 1] = 2.0 / len(idx) * (q[r, 1] - m[1])
        return J

    return T.Custom(2, value, jacobian, robots=robots, name="my variance")


def custom_goal(robot, p0, v):
    p0 = np.asarray(p0, float)
    v = np.asarray(v, float)

    def value(q, t):
        assert q.ndim == 2 and q.shape[1] == 2  # documented: q comes as (N, 2)
        return q[robot] - (p0 + v * t)

    def jacobian(q, t):
        J = np.zeros((2, q.size))
        J[:, 2 * robot : 2 * robot + 2] = np.eye(2)
        return J

    return T.Custom(2, value, jacobian, time_derivative=lambda q, t: -v, robots=[robot])


def test_custom_matches_builtin_variance_on_subset():
    rng = np.random.default_rng(31)
    for _ in range(20):
        n = int(rng.integers(3, 8))
        k = int(rng.integers(2, n + 1))
        robots = [int(x) for x in rng.choice(n, k, replace=False)]
        target = rng.uniform(0, 1, 2)
        q = random_team(rng, n)
        mine = custom_variance(target, robots)
        ref = T.Variance(target, robots=robots)
        assert mine.dim == 2 and list(mine.robots) == robots
        np.testing.assert_allclose(mine.value(q), ref.value(q), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(mine.jacobian(q), ref.jacobian(q), rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(mine.time_derivative(q), np.zeros(2))
        np.testing.assert_allclose(mine.value(q.reshape(-1)), ref.value(q), rtol=1e-12, atol=1e-14)


def test_custom_with_time_derivative_matches_moving_goal():
    rng = np.random.default_rng(32)
    for _ in range(20):
        p0, v = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
        t = float(rng.uniform(0, 3))
        q = random_team(rng, 4)
        mine = custom_goal(2, p0, v)
        ref = T.Goal(2, ts.Path.constant_velocity(p0, v))
        np.testing.assert_allclose(mine.value(q, t), ref.value(q, t), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(mine.jacobian(q, t), ref.jacobian(q, t), rtol=0, atol=0)
        np.testing.assert_allclose(mine.time_derivative(q, t), ref.time_derivative(q, t), rtol=1e-15)
        assert close(mine.jacobian(q, t), fd_jacobian(mine, q, t), FD_TOL)


def test_custom_jacobian_columns_outside_declared_robots_are_dropped():
    # the callable returns garbage in robot 0's columns; only robot 1 is declared
    task = T.Custom(
        1,
        value=lambda q, t: [q[1, 0]],
        jacobian=lambda q, t: np.array([[7.0, 7.0, 1.0, 0.0, 7.0, 7.0]]),
        robots=[1],
    )
    q = np.zeros((3, 2))
    np.testing.assert_array_equal(task.jacobian(q), [[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])


def test_custom_task_in_hierarchy_with_builtin_tasks():
    """A Custom circle + built-in tasks gives the same q̇ as the built-in circle."""
    rng = np.random.default_rng(33)
    for _ in range(20):
        q = random_team(rng, 3)
        c = rng.uniform(-1, 1, 2)
        r = 0.8

        def value(qq, t, c=c):
            d = qq[0] - c
            return [0.5 * d @ d - 0.5 * r * r]

        def jacobian(qq, t, c=c):
            J = np.zeros((1, qq.size))
            J[0, 0:2] = qq[0] - c
            return J

        mine = T.Custom(1, value, jacobian, robots=[0], name="circle")
        builtin = T.Circle(0, c, r)
        obstacle = T.Obstacle(1, rng.uniform(-3, 3, 2) + 10.0, 0.3)
        mean = T.Mean((0.1, 0.2))
        goal = T.Goal(2, (1.0, 1.0))

        def hierarchy(circle):
            levels = []
            for group in ([obstacle], [circle, goal], [mean]):
                J = np.vstack([tk.jacobian(q) for tk in group])
                e = np.concatenate([tk.value(q) for tk in group])
                levels.append(ts.Level(J, -1.5 * e))
            return ts.solve_hierarchy(levels)

        a, b = hierarchy(mine), hierarchy(builtin)
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=1e-12, atol=1e-12)
        assert [L.rank for L in a.levels] == [L.rank for L in b.levels]
        np.testing.assert_allclose([L.residual for L in a.levels], [L.residual for L in b.levels], atol=1e-11)
        # the custom task's own rate is achieved (levels 1-2 feasible here)
        e_c = np.asarray(mine.value(q))
        np.testing.assert_allclose(mine.jacobian(q) @ a.qdot, -1.5 * e_c, rtol=1e-9, atol=1e-10)


def test_distance_metadata_is_a_property_of_the_core_task():
    """Distance tasks say so themselves (the controller's triggers read it), and the
    registry's ``distance_task`` flag of each built-in kind agrees with its core task."""
    from teamstack.scenario.registry import TASK_KINDS

    cases = {
        "obstacle": (T.Obstacle(0, (1.0, 0.0), 0.3), 0.3),
        "pair_avoidance": (T.PairAvoidance(0, 1, 0.45), 0.45),
        "circle": (T.Circle(0, (0.0, 0.0), 1.0), 0.0),
        "goal": (T.Goal(0, (1.0, 1.0)), 0.0),
        "mean": (T.Mean((0.1, 0.2)), 0.0),
        "variance": (T.Variance((0.5, 0.5)), 0.0),
        "adjacent_distance": (T.AdjacentDistance(2.0), 0.0),
        "custom": (T.Custom(1, value=lambda q, t: [q[0, 0]], jacobian=lambda q, t: np.eye(1, 2 * len(q))), 0.0),
    }
    for kind, (task, ds) in cases.items():
        assert task.kind == kind
        assert task.is_distance == (ds > 0.0), kind
        assert task.safety_distance == ds, kind
        if kind in TASK_KINDS:
            assert TASK_KINDS[kind].distance_task == task.is_distance, kind
