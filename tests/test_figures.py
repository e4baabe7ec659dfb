"""Figures of a run: envelope decimation, derived series (time base, wheel
speeds, rejoin windows) against closed forms, and properties of the drawn
figures (task colours, signed distances, legends beside the data)."""

from __future__ import annotations

from typing import cast


import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import teamstack as ts
from teamstack.viz import plots
from teamstack.viz.decimate import decimate, envelope_indices


# ---------------------------------------------------------------------------
# envelope decimation
# ---------------------------------------------------------------------------


def _series(K=20000, seed=0):
    rng = np.random.default_rng(seed)
    y = np.cumsum(rng.normal(0, 0.01, K))
    jumps = rng.choice(K - 1, 5, replace=False)
    for j, k in enumerate(jumps):
        y[k + 1:] += 0.5 + j  # steps of 0.5 .. 4.5
    y[3000:3500] = np.nan  # a gap (task off)
    y[12345] = 40.0  # a spike
    return np.arange(K) * 1e-3, y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_decimation_keeps_extrema_jump_and_gaps(seed):
    t, y = _series(seed=seed)
    td, yd = decimate(t, y, max_points=1200)
    assert len(yd) < len(y) / 10
    # the extrema are samples of the output
    assert np.nanmax(yd) == np.nanmax(y) and np.nanmin(yd) == np.nanmin(y)
    # the largest one-step jump of the original is a one-step jump of the output
    dy = np.abs(np.diff(y))
    k = int(np.nanargmax(dy))
    ddy = np.abs(np.diff(yd))
    assert np.nanmax(ddy) >= dy[k]
    i = int(np.searchsorted(td, t[k]))
    assert td[i] == t[k] and td[i + 1] == t[k + 1]
    # per bucket of the output, the original's min and max within that stretch are kept
    idx = envelope_indices(y, 200)
    edges = np.linspace(0, len(y), 201).round().astype(int)
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[a:b]
        if np.any(np.isfinite(seg)):
            kept = y[idx[(idx >= a) & (idx < b)]]
            assert np.nanmax(kept) == np.nanmax(seg) and np.nanmin(kept) == np.nanmin(seg)
    # the gap stays a gap: the same number of NaN runs, bounded by the same samples
    runs = lambda v: int(np.sum(np.diff(np.isnan(v).astype(int)) == 1))  # noqa: E731
    assert runs(yd) == runs(y) == 1
    assert td[np.isnan(yd)].min() == t[3000] and td[np.isnan(yd)].max() == t[3499]


def test_decimation_leaves_short_series_alone():
    t, y = np.arange(100.0), np.sin(np.arange(100.0))
    td, yd = decimate(t, y, max_points=2400)
    assert td is t and yd is y


# ---------------------------------------------------------------------------
# derived series against closed forms
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def exp1():
    return ts.simulate(ts.load_scenario("exp1"))


def test_time_base_is_the_quintic_of_each_window(exp1):
    r = exp1
    i = r.task_names.index("goal_R1")
    zeta, zeta_dot = plots.time_base(r, i)
    t0, tf = r.tbg_t0[i], r.tbg_tf[i]
    s = np.clip((r.t - t0) / (tf - t0), 0, 1)
    assert np.allclose(zeta, 10 * s**3 - 15 * s**4 + 6 * s**5, atol=1e-12)
    assert np.allclose(zeta_dot, (30 * s**2 - 60 * s**3 + 30 * s**4) / (tf - t0), atol=1e-12)
    # alpha as applied = zeta_dot / (1 - zeta + delta) (alpha0 = 0) wherever the task is fully on
    d = r.delta[i]
    on = (r.t > t0 + 1.5) & (r.t < tf)
    assert np.allclose(r.gain[on, i], zeta_dot[on] / (1 - zeta[on] + d), rtol=1e-6, atol=1e-9)


def test_rejoin_windows_start_where_the_activation_rises_again(exp1):
    r = exp1
    spec = {t["name"]: t for t in r.scenario["tasks"]}
    giving_way = [n for n, t in spec.items() if t.get("yield_to")]
    assert giving_way == ["circle_R2"]  # R2 gives way to R1 in Experiment 1
    for name in giving_way:
        i = r.task_names.index(name)
        windows = plots.rejoin_windows(r, i)
        assert windows, name
        a = r.activation[:, i]
        for t_start, t_end in windows:
            k = int(np.searchsorted(r.t, t_start))
            assert a[k + 1] > a[k] and np.any(a[:k] > a[k])  # it rises here, after having fallen
            assert t_end - t_start == pytest.approx(spec[name]["rejoin_time"])
            # the applied gain is the fresh TBG over that window (closed form of eq. 19)
            a0, d = spec[name]["gain"]["alpha0"], spec[name]["gain"]["delta"]
            sel = (r.t >= t_start) & (r.t <= min(t_end, r.t[-1]))
            s = (r.t[sel] - t_start) / (t_end - t_start)
            zeta = 10 * s**3 - 15 * s**4 + 6 * s**5
            zeta_dot = (30 * s**2 - 60 * s**3 + 30 * s**4) / (t_end - t_start)
            assert np.allclose(r.gain[sel, i], a0 + zeta_dot / (1 - zeta + d), rtol=1e-9, atol=1e-12)
    # a task that never gives way has none
    for name in ("circle_R1", "circle_R3"):
        assert plots.rejoin_windows(r, r.task_names.index(name)) == []


def test_wheel_speeds_match_the_io_linearization(exp1):
    r = exp1
    series = plots.wheel_speed_series(r)
    assert set(series) == set(r.robot_names)
    for j, name in enumerate(r.robot_names):
        spec = {x["name"]: x for x in r.scenario["robots"]}[name]
        L, b = spec["lookahead"], spec["axle_length"]
        th = r.pose[:, j, 2]
        ux, uy = r.qdot[:, j, 0], r.qdot[:, j, 1]
        v = np.cos(th) * ux + np.sin(th) * uy
        w = (-np.sin(th) * ux + np.cos(th) * uy) / L
        assert np.allclose(series[name]["right_demand"], v + w * b / 2, atol=1e-12)
        assert np.allclose(series[name]["left_demand"], v - w * b / 2, atol=1e-12)
        lim = spec["max_wheel_speed"]
        assert series[name]["limit"] == lim
        assert np.all(np.abs(series[name]["right"]) <= lim + 1e-12)
        assert np.all(np.abs(series[name]["left"]) <= lim + 1e-12)


# ---------------------------------------------------------------------------
# properties of the drawn figures
# ---------------------------------------------------------------------------


def _data_lines(fig):
    return [(ax, ln) for ax in fig.axes for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def test_one_colour_per_task_in_every_figure(exp1):
    r = exp1
    colors = plots.task_colors(r)
    assert len(set(map(str, colors.values()))) == r.n_tasks
    seen = 0
    for fig in (plots.fig_errors(r, True), plots.fig_activations(r), plots.fig_gains(r)):
        for _, ln in _data_lines(fig):
            label = ln.get_label()
            names = [n for n in r.task_names if n in label.split() or label.startswith(n + " ")]
            if names:
                assert matplotlib.colors.same_color(ln.get_color(), colors[names[0]]), label
                seen += 1
    assert seen >= r.n_tasks


def test_distance_tasks_plotted_signed_with_the_safety_distance_at_zero():
    sc = ts.load_scenario("fig2")
    r = ts.simulate(sc.variant("long"))
    i = r.task_names.index("avoid")
    fig = plots.fig_errors(r, True)
    ax = next(a for a in fig.axes if any(str(ln.get_label()).startswith("avoid") for ln in a.get_lines()))
    assert ax.get_yscale() == "linear"
    ln = next(ln for ln in ax.get_lines() if str(ln.get_label()).startswith("avoid"))
    x, y = cast("tuple[np.ndarray, np.ndarray]", ln.get_data())
    d = np.linalg.norm(r.q[:, 0, :] - r.obstacle_position[:, 0, :], axis=1)
    expected = d - r.obstacle_safety[0]
    on = r.activation[:, i] > 0
    k = np.searchsorted(r.t, x[np.isfinite(y)])
    assert np.allclose(y[np.isfinite(y)], expected[k], atol=1e-9)
    assert np.all(on[k])
    # a zero line (the safety distance) is drawn
    assert any(np.allclose(ln.get_ydata(), 0.0) and ln.get_linestyle() == "--" for ln in ax.get_lines()
               if str(ln.get_label()).startswith("_") and len(cast(np.ndarray, ln.get_ydata())) == 2)


@pytest.mark.parametrize("builder", ["fig_birdseye", "fig_velocities", "fig_wheels", "fig_errors",
                                     "fig_activations", "fig_gains", "fig_overview"])
def test_legends_beside_the_data(exp1, builder):
    fn = getattr(plots, builder)
    fig = fn(exp1, True) if builder in ("fig_errors", "fig_overview") else fn(exp1)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    for leg in legends:
        lb = leg.get_window_extent(renderer)
        assert lb.x0 >= -1 and lb.y0 >= -1 and lb.x1 <= W + 1 and lb.y1 <= H + 1  # not cut off
        for ax in fig.axes:
            if ax.get_visible():
                assert not lb.overlaps(ax.get_window_extent(renderer)), (builder, ax.get_title())


def test_every_dashed_or_dotted_line_has_a_legend_entry(exp1):
    for fig in (plots.fig_errors(exp1, True), plots.fig_gains(exp1)):
        entries = [t.get_text() for ax in fig.axes if (lg := ax.get_legend()) for t in lg.get_texts()]
        styles = {ln.get_linestyle() for ax in fig.axes for ln in ax.get_lines()
                  if str(ln.get_label()).startswith("_") and len(cast(np.ndarray, ln.get_xdata())) == 2}
        if "--" in styles:
            assert any("t_f" in e or "safety distance" in e for e in entries)
        assert any("t_f" in e for e in entries)
        if fig is not None and any(len(ax.patches) for ax in fig.axes):
            assert any("rejoin" in e for e in entries)
    err = plots.fig_errors(exp1, True)
    entries = [t.get_text() for ax in err.axes if (lg := ax.get_legend()) for t in lg.get_texts()]
    assert any("residual" in e and "undisturbed" in e for e in entries)


def test_birdseye_of_global_tasks_draws_the_formation_reached():
    r = ts.simulate(ts.load_scenario("exp2"))
    fig = plots.fig_birdseye(r)
    ax = fig.axes[0]
    assert not [p for p in ax.patches if type(p).__name__ == "Polygon"]  # no prescribed polygon
    final = r.q[-1]
    rings = [ln for ln in ax.get_lines()
             if ln.get_marker() == "o" and len(cast(np.ndarray, ln.get_xdata())) == r.n_robots]
    assert rings and np.allclose(np.column_stack(rings[0].get_data()), final)
    text = " ".join(t.get_text() for t in fig.texts)
    assert "regulated" in text and "5 of the 12 coordinates" in text


def test_cli_formats_png_by_default_pdf_on_request(tmp_path):
    from teamstack import cli

    assert cli.main(["run", "fig1", "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert {p.suffix for p in (tmp_path / "a").glob("*.*") if p.suffix in (".png", ".pdf")} == {".png"}
    assert cli.main(["run", "fig1", "--out", str(tmp_path / "b"), "--quiet", "--formats", "png,pdf",
                     "--jobs", "1"]) == 0
    pngs = {p.stem for p in (tmp_path / "b").glob("*.png")}
    assert pngs and pngs == {p.stem for p in (tmp_path / "b").glob("*.pdf")}
    assert cli.main(["run", "fig1", "--out", str(tmp_path / "c"), "--quiet", "--formats", "png,nope"]) == 2
    assert not (tmp_path / "c").exists()


def test_validate_accepts_a_bundled_name(capsys):
    from teamstack import cli

    assert cli.main(["validate", "exp1"]) == 0
    assert capsys.readouterr().out.startswith("exp1: ok (3 robots")
    assert cli.main(["validate", "no_such_scenario"]) == 2
    assert "bundled scenarios:" in capsys.readouterr().err


def test_mp4_hint_is_the_video_extra_and_following_it_writes_an_mp4(tmp_path):
    """The hint names the `video` extra; its packages (installed by the test
    extra, as following the hint would) write an H.264 MP4."""
    import tomllib
    from pathlib import Path

    from teamstack.viz.animate import VIDEO_EXTRA, animate_result

    meta = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    extras = meta["project"]["optional-dependencies"]
    assert VIDEO_EXTRA == f"{meta['project']['name']}[video]"
    names = {d.split(">")[0].split("=")[0].strip() for d in extras["video"]}
    assert names == {"imageio", "imageio-ffmpeg"}
    assert names <= {d.split(">")[0].split("=")[0].strip() for d in extras["test"]}
    r = ts.simulate(ts.load_scenario("fig1"))
    d = r.save(tmp_path / "fig1")
    out = animate_result(d, tmp_path / "fig1.mp4", fps=10, max_frames=12)
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and out.stat().st_size > 2000


def test_birdseye_draws_each_circle_and_target_in_its_tasks_colour():
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Circle

    text = """\
robots:
  - {name: A, model: single_integrator, pose: [1.0, 0.0]}
  - {name: B, model: single_integrator, pose: [0.0, -1.5]}
tasks:
  - {name: ring_A, kind: circle, robots: A, center: [0, 0], radius: 0.7, level: 1, gain: {type: constant, alpha: 1}}
  - {name: ring_B, kind: circle, robots: B, center: [0, 0], radius: 1.3, level: 1, gain: {type: constant, alpha: 1}}
  - {name: goal_A, kind: goal, robots: A, target: [0.0, 0.7], level: 2, gain: {type: constant, alpha: 1}}
simulation: {duration: 1.0, control_period: 0.05}
"""
    r = ts.simulate(ts.scenario.parse_scenario(text, source="rings.yaml"))
    colours = plots.task_colors(r)
    assert len(set(colours.values())) == 3
    ax = plots.fig_birdseye(r).axes[0]
    for task, radius in (("ring_A", 0.7), ("ring_B", 1.3)):
        circles = [p for p in ax.patches if isinstance(p, Circle) and abs(p.get_radius() - radius) < 1e-12]
        assert len(circles) == 1, task
        assert circles[0].get_edgecolor() == pytest.approx(to_rgba(colours[task]))
    legend = ax.get_legend()
    assert legend is not None
    entries = [t.get_text() for t in legend.get_texts()]
    assert any("ring_A" in e for e in entries) and any("ring_B" in e for e in entries)
    targets = [ln for ln in ax.get_lines() if np.allclose(np.column_stack(ln.get_data()), [[0.0, 0.7]])]
    assert targets and to_rgba(targets[0].get_markeredgecolor()) == pytest.approx(to_rgba(colours["goal_A"]))
