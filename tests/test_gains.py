"""Gains (docs/design.md#gains): TBG terminal attractor against the closed form of
eq. (29), a numerical integration of ė = −α(t) e, the quintic time base written
here, and construction-time validation."""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import pytest

import teamstack as ts
from teamstack.gains import TBG, Constant

scipy_integrate = pytest.importorskip("scipy.integrate")


def quintic(t, t0, tf):
    s = np.clip((np.asarray(t, float) - t0) / (tf - t0), 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def quintic_dot(t, t0, tf):
    T = tf - t0
    s = (np.asarray(t, float) - t0) / T
    inside = (s > 0) & (s < 1)
    return np.where(inside, (30 * s**2 - 60 * s**3 + 30 * s**4) / T, 0.0)


def closed_form_ratio(t, t0, tf, alpha0, delta):
    """Eq. (29): e(t)/e(t0) = e^{−α0 (t−t0)} (1 − ζ(t) + δ)/(1 + δ)."""
    return np.exp(-alpha0 * (np.asarray(t, float) - t0)) * (1 - quintic(t, t0, tf) + delta) / (1 + delta)


CONFIGS = [
    # t0, tf, alpha0, delta
    (0.0, 2.0, 0.0, 0.01),
    (1.0, 3.5, 0.3, 0.05),
    (-2.0, 8.0, 0.0, 0.001),
    (5.0, 5.5, 1.0, 0.09),
]


@pytest.mark.parametrize("t0, tf, alpha0, delta", CONFIGS)
def test_integrated_error_matches_eq29(t0, tf, alpha0, delta):
    g = TBG(t0, tf, alpha0=alpha0, delta=delta)
    times = np.linspace(t0, tf + 0.5 * (tf - t0), 61)
    sol = scipy_integrate.solve_ivp(
        lambda t, e: -cast(float, g.alpha(float(t))) * e,
        (t0, times[-1]),
        [1.0],
        t_eval=times,
        method="DOP853",
        rtol=1e-12,
        atol=1e-16,
        max_step=(tf - t0) / 200,
    )
    assert sol.success
    expected = closed_form_ratio(times, t0, tf, alpha0, delta)
    np.testing.assert_allclose(sol.y[0], expected, rtol=1e-6, atol=0)
    # the library's own closed form too
    np.testing.assert_allclose(cast(np.ndarray, g.error_ratio(times)), expected, rtol=1e-10)  # 1 − ζ cancels near tf


def rk4_final(g, e0, t0, t1, steps):
    h = (t1 - t0) / steps
    e, t = float(e0), t0
    for _ in range(steps):
        k1 = -g.alpha(t) * e
        k2 = -g.alpha(t + h / 2) * (e + h / 2 * k1)
        k3 = -g.alpha(t + h / 2) * (e + h / 2 * k2)
        k4 = -g.alpha(t + h) * (e + h * k3)
        e += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return e


@pytest.mark.parametrize("alpha0", [0.0, 0.4])
def test_error_at_tf_is_independent_of_initial_error(alpha0):
    t0, tf, delta = 0.5, 2.5, 0.01
    g = TBG(t0, tf, alpha0=alpha0, delta=delta)
    expected = math.exp(-alpha0 * (tf - t0)) * delta / (1 + delta)
    assert g.residual_ratio == pytest.approx(expected, rel=1e-14)
    ratios = []
    for e0 in (1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3):
        ef = rk4_final(g, e0, t0, tf, 4000)
        ratios.append(ef / e0)
        assert ef == pytest.approx(e0 * expected, rel=1e-6)
    # the same ratio for every initial error (six orders of magnitude)
    assert np.ptp(ratios) <= 1e-12 * expected


def test_alpha_endpoints_and_after_tf():
    for t0, tf, alpha0, delta in CONFIGS:
        g = TBG(t0, tf, alpha0=alpha0, delta=delta)
        assert g.alpha(t0) == pytest.approx(alpha0, abs=1e-15)
        assert g.zeta_dot(t0) == 0.0
        after = np.linspace(tf, tf + 10, 50)
        np.testing.assert_allclose(cast(np.ndarray, g.alpha(after)), alpha0, atol=1e-15)
        before = np.linspace(t0 - 5, t0, 20)
        np.testing.assert_allclose(cast(np.ndarray, g.alpha(before)), alpha0, atol=1e-15)
        np.testing.assert_array_equal(g.zeta(after), 1.0)
        np.testing.assert_array_equal(g.zeta(before), 0.0)
        # α(t) = α0 + ζ̇ / (1 − ζ + δ) everywhere
        t = np.linspace(t0 - 1, tf + 1, 401)
        np.testing.assert_allclose(
            cast(np.ndarray, g.alpha(t)), alpha0 + quintic_dot(t, t0, tf) / (1 - quintic(t, t0, tf) + delta),
            rtol=1e-9, atol=1e-12
        )
        assert g.t0 == t0 and g.tf == tf and g.alpha0 == alpha0 and g.delta == delta
        assert g.is_tbg


def test_zeta_and_zeta_dot_against_quintic():
    rng = np.random.default_rng(29)
    for _ in range(10):
        t0 = float(rng.uniform(-5, 5))
        tf = t0 + float(rng.uniform(0.1, 20))
        g = TBG(t0, tf)
        t = np.sort(rng.uniform(t0 - 1, tf + 1, 300))
        np.testing.assert_allclose(cast(np.ndarray, g.zeta(t)), quintic(t, t0, tf), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(cast(np.ndarray, g.zeta_dot(t)), quintic_dot(t, t0, tf), rtol=1e-9,
                                   atol=1e-12 / (tf - t0))
        # ζ̇ against central finite differences of ζ
        h = 1e-6 * (tf - t0)
        inner = t[(t > t0 + 2 * h) & (t < tf - 2 * h)]
        fd = (cast(np.ndarray, g.zeta(inner + h)) - cast(np.ndarray, g.zeta(inner - h))) / (2 * h)
        np.testing.assert_allclose(cast(np.ndarray, g.zeta_dot(inner)), fd, rtol=1e-6, atol=1e-6 / (tf - t0))
        # float and array inputs agree; shape is kept
        for x in inner[:5]:
            assert g.zeta(float(x)) == pytest.approx(float(cast(np.ndarray, g.zeta(np.array([x])))[0]), rel=0, abs=0)
        grid = inner[:6].reshape(2, 3)
        assert np.shape(cast(np.ndarray, g.alpha(grid))) == (2, 3)
        # ζ monotone in [0, 1]
        z = cast(np.ndarray, g.zeta(np.linspace(t0, tf, 1001)))
        assert np.all(np.diff(z) >= 0) and z[0] == 0.0 and z[-1] == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("T, delta, alpha0", [(2.0, 0.01, 0.0), (20.0, 0.001, 0.2), (0.5, 0.09, 1.0), (1.0, 1e-6, 0.0)])
def test_peak_alpha_against_dense_sampling(T, delta, alpha0):
    g = TBG(1.0, 1.0 + T, alpha0=alpha0, delta=delta)
    t = np.linspace(1.0, 1.0 + T, 400001)
    sampled = float(np.max(cast(np.ndarray, g.alpha(t))))
    # independent: sample the formula written here
    mine = float(np.max(alpha0 + quintic_dot(t, 1.0, 1.0 + T) / (1 - quintic(t, 1.0, 1.0 + T) + delta)))
    assert sampled == pytest.approx(mine, rel=1e-8)
    assert g.peak_alpha >= sampled * (1 - 1e-9)
    assert g.peak_alpha <= sampled * (1 + 1e-5)
    # small-δ asymptote of docs/design.md#gains: α_max ≈ 3.42 / (T δ^{1/3}) (+ α0)
    if delta <= 1e-4:
        assert g.peak_alpha - alpha0 == pytest.approx(3.42 / (T * delta ** (1 / 3)), rel=0.05)
    # peak shortly before tf
    t_peak = t[int(np.argmax(cast(np.ndarray, g.alpha(t))))]
    assert 1.0 + 0.5 * T < t_peak < 1.0 + T


def test_constant_gain():
    g = Constant(2.5)
    assert g.value == 2.5
    assert not g.is_tbg
    t = np.linspace(0, 3, 31)
    np.testing.assert_allclose(cast(np.ndarray, g.alpha(t)), 2.5)
    assert g.alpha(1.0) == 2.5
    assert g.peak_alpha == 2.5
    np.testing.assert_allclose(cast(np.ndarray, g.error_ratio(t)), np.exp(-2.5 * t), rtol=1e-13)


def test_shifted_moves_the_window():
    g = TBG(0.0, 2.0, alpha0=0.1, delta=0.02)
    s = g.shifted(3.0)
    t = np.linspace(-1, 6, 71)
    np.testing.assert_allclose(cast(np.ndarray, s.alpha(t + 3.0)), cast(np.ndarray, g.alpha(t)), rtol=1e-12, atol=1e-15)
    assert s.residual_ratio == pytest.approx(g.residual_ratio, rel=1e-14)


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------

NAN = float("nan")
INF = float("inf")

BAD_TBG = [
    (dict(t0=0.0, tf=0.0), "tf"),
    (dict(t0=1.0, tf=0.5), "tf"),
    (dict(t0=0.0, tf=2.0, delta=0.0), "delta"),
    (dict(t0=0.0, tf=2.0, delta=-0.01), "delta"),
    (dict(t0=0.0, tf=2.0, alpha0=-0.1), "alpha0"),
    (dict(t0=NAN, tf=2.0), "t0"),
    (dict(t0=0.0, tf=NAN), "tf"),
    (dict(t0=0.0, tf=INF), "tf"),
    (dict(t0=0.0, tf=2.0, alpha0=NAN), "alpha0"),
    (dict(t0=0.0, tf=2.0, delta=NAN), "delta"),
    (dict(t0=0.0, tf=2.0, delta=INF), "delta"),
]


@pytest.mark.parametrize("kwargs, name", BAD_TBG)
def test_tbg_validation(kwargs, name):
    with pytest.raises(ts.TeamstackError) as info:
        TBG(**kwargs)
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert msg.split(":")[0].strip() == name or f"{name}:" in msg, msg
    assert "expected" in msg


@pytest.mark.parametrize("alpha", [0.0, -1.0, NAN, INF, -INF])
def test_constant_validation(alpha):
    with pytest.raises(ts.TeamstackError) as info:
        Constant(alpha)
    assert isinstance(info.value, ValueError)
    assert "alpha" in str(info.value)
    assert "expected" in str(info.value)


def test_valid_edge_parameters_accepted():
    g = TBG(0.0, 1e-3, alpha0=0.0, delta=1e-12)
    assert np.isfinite(g.peak_alpha)
    assert g.residual_ratio == pytest.approx(1e-12, rel=1e-9)
