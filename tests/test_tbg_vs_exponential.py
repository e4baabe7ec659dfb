"""The bundled comparison of an exponential (constant) gain with TBG
(``tbg_vs_exponential``): run through the command line, checked on the saved
results against the closed forms of both gains."""

from __future__ import annotations

import math

import numpy as np
import pytest

import teamstack as ts
from teamstack.cli import main
from teamstack.viz import plots

NAME = "tbg_vs_exponential"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("tve") / NAME
    assert main(["run", NAME, "--out", str(out), "--quiet", "--format", "png"]) == 0
    return out, {"base": ts.load_result(out), **{v: ts.load_result(out / v) for v in ("exponential",
                                                                                       "exponential_fast")}}


def _series(r, name):
    """(k0, e0, ‖e(t)‖, speed of the task's robot): k0 is the first active sample."""
    i = r.task_names.index(name)
    k0 = int(np.argmax(r.activation[:, i] > 0))
    err = np.linalg.norm(r.task_error[name], axis=1)
    j = r.robot_names.index(r.task_robots[i][0])
    return k0, float(err[k0]), err, np.linalg.norm(r.qdot[:, j, :], axis=1)


def _quintic(s):
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _held(r, k0, e0, alpha_of_t):
    """The error of ė = −α(t_k) e with the command held over each control period Δ (a single
    integrator integrates a held velocity exactly): e(t_k0+n) = e0 Π_{m<n} (1 − α(t_m) Δ)."""
    dt = float(r.scenario["simulation"]["control_period"])
    factors = 1.0 - alpha_of_t(r.t[k0:-1]) * dt
    return e0 * np.concatenate([[1.0], np.cumprod(factors)])


def test_the_figure_is_written_where_gains_are_compared(runs):
    out, results = runs
    png = out / "compare_convergence.png"
    assert png.exists() and png.stat().st_size > 20000
    assert plots.gain_compared_tasks(results) == ["reach_R1", "reach_R2", "reach_R3", "reach_R4"]
    # runs that do not compare gains do not get it
    assert plots.gain_compared_tasks({"a": results["base"], "b": results["base"]}) == []


def test_tbg_arrives_at_tf_from_every_initial_error(runs):
    r = runs[1]["base"]
    e0s = []
    for i, name in enumerate(r.task_names):
        t0, tf, d, a0 = r.tbg_t0[i], r.tbg_tf[i], r.delta[i], r.tbg_alpha0[i]
        assert a0 == 0.0
        k0, e0, err, speed = _series(r, name)
        assert r.t[k0] == pytest.approx(t0, abs=0.01)
        e0s.append(e0)
        # eq. 19 under ė = −α e: e(t) = e0 (1 − ζ + δ)/(1 + δ) over the window, whatever e0
        # (zero-order hold over the 5 ms control period: within a few per cent)
        sel = (r.t >= t0) & (r.t <= tf)
        zeta = _quintic((r.t[sel] - t0) / (tf - t0))
        np.testing.assert_allclose(err[sel], e0 * (1 - zeta + d) / (1 + d), rtol=0.05)

        def alpha(t, t0=t0, tf=tf, d=d):
            s = np.clip((t - t0) / (tf - t0), 0.0, 1.0)
            return (30 * s**2 - 60 * s**3 + 30 * s**4) / (tf - t0) / (1 - _quintic(s) + d)
        np.testing.assert_allclose(err[k0:], _held(r, k0, e0, alpha), rtol=1e-4, atol=1e-9)
        residual = e0 * d / (1 + d)
        k_tf = int(np.argmin(abs(r.t - tf)))
        assert err[k_tf] <= 1.05 * residual, name
        assert err[int(np.argmin(abs(r.t - (t0 + 0.8 * (tf - t0)))))] >= 3 * residual, name
        # it starts from rest and peaks at e0·ζ̇_max/(1 + δ), ζ̇_max = 1.875/T
        assert speed[k0] <= 1e-3 * speed.max()
        assert speed.max() == pytest.approx(e0 * 1.875 / (tf - t0) / (1 + d), rel=0.01)
    assert max(e0s) / min(e0s) >= 8.0  # initial errors over almost a decade


def _alpha(r, name):
    gain = next(t for t in r.scenario["tasks"] if t["name"] == name)["gain"]
    assert gain["type"] == "constant"
    return float(gain["alpha"])


def test_a_constant_gain_jumps_at_the_switch_on_and_arrives_at_no_prescribed_time(runs):
    base = runs[1]["base"]
    i = base.task_names.index("reach_R1")
    t0, tf, d = base.tbg_t0[i], base.tbg_tf[i], base.delta[i]
    T, level = tf - t0, d / (1 + d)
    for variant in ("exponential", "exponential_fast"):
        r = runs[1][variant]
        for name in r.task_names:
            alpha = _alpha(r, name)
            k0, e0, err, speed = _series(r, name)
            # eq. 5: e(t) = e0 exp(−α (t − t0)), whatever e0 (the held command: (1 − α Δ) per period)
            np.testing.assert_allclose(err[k0:], e0 * np.exp(-alpha * (r.t[k0:] - r.t[k0])), rtol=0.05)
            np.testing.assert_allclose(err[k0:], _held(r, k0, e0, lambda t, a=alpha: np.full_like(t, a)),
                                       rtol=1e-4, atol=1e-12)
            # the speed jumps from rest to α e0 at the switch-on (within one control period)
            assert speed[k0 - 1] == 0.0
            assert speed[k0 + 1] == pytest.approx(alpha * e0, rel=0.02)
            # it reaches the TBG's residual level δ/(1 + δ) at t0 + ln((1 + δ)/δ)/α: set by α, not
            # prescribed (the same for every e0)
            arrive = r.t[int(np.argmax(err <= level * e0))]
            assert arrive == pytest.approx(r.t[k0] + math.log((1 + d) / d) / alpha, abs=0.02)
    # with the TBG's peak speed, the constant gain is still at exp(−α T) of e0 at t_f
    r = runs[1]["exponential"]
    for name in r.task_names:
        k0, e0, err, _ = _series(r, name)
        alpha = _alpha(r, name)
        assert alpha == pytest.approx(1.875 / T / (1 + d), rel=1e-3)
        assert err[int(np.argmin(abs(r.t - tf)))] >= 10 * level * e0
    # the constant gain that is at the residual at t_f jumps to ln((1 + δ)/δ)(1 + δ)/1.875 = 2.49 times
    # the TBG's peak speed (and without bound as δ → 0; TBG's peak does not depend on δ)
    r = runs[1]["exponential_fast"]
    for name in r.task_names:
        alpha = _alpha(r, name)
        assert alpha == pytest.approx(math.log((1 + d) / d) / T, rel=1e-3)
        _, _, _, speed = _series(r, name)
        _, _, _, tbg_speed = _series(base, name)
        assert speed.max() / tbg_speed.max() == pytest.approx(math.log((1 + d) / d) * (1 + d) / 1.875, rel=0.02)
