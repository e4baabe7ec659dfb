"""The animation's frames (real matplotlib, real pixels): robot names that
follow the robots, a legend of robots and tasks, the time, and each task's
artists appearing only when the task switches on."""

from __future__ import annotations

from typing import cast

import numpy as np
import pytest
from matplotlib.colors import to_rgb

import teamstack as ts
from teamstack.viz.animate import _Renderer, animate_result
from teamstack.viz.plots import task_colors

SCENARIO = """\
name: anim
robots:
  - {name: U1, model: unicycle, preset: create1, pose: [0.0, 0.0, 0.0]}
  - {name: S1, model: single_integrator, pose: [0.0, 1.2]}
obstacles:
  - {name: O1, position: [0.8, 0.05], safety_distance: 0.2}
tasks:
  - {name: avoid, kind: obstacle, obstacle: O1, robots: U1, level: 1, between: centres,
     gain: {type: constant, alpha: 2.0}, trigger: {policy: early, activation_distance: 0.45},
     transition: {shape: cosine, duration: 0.3}}
  - {name: goal_U1, kind: goal, robots: U1, target: [1.6, 0.0], level: 2, gain: {type: tbg, t0: 1.0, tf: 5.0},
     active: {start: 1.0}, transition: {shape: cosine, duration: 0.5}}
  - {name: goal_S1, kind: goal, robots: S1, target: [1.0, 1.5], level: 2, gain: {type: constant, alpha: 1.0}}
simulation: {duration: 6.0, control_period: 0.02}
"""


@pytest.fixture(scope="module")
def run():
    result = ts.simulate(ts.scenario.parse_scenario(SCENARIO, source="anim.yaml"))
    return result, _Renderer(result)


def _index(result, time: float) -> int:
    return int(np.argmin(np.abs(result.t - time)))


def _colour_pixels_near(image: np.ndarray, renderer: _Renderer, xy, colour, radius_px: int = 14) -> int:
    """Pixels within radius_px of data point xy whose colour is that of the task."""
    h = image.shape[0]
    px, py = renderer.ax.transData.transform(xy)
    col, row = int(round(px)), int(round(h - py))
    patch = image[max(row - radius_px, 0): row + radius_px, max(col - radius_px, 0): col + radius_px].astype(float)
    target = np.array(to_rgb(colour)) * 255.0
    return int(np.count_nonzero(np.max(np.abs(patch - target), axis=2) < 40.0))


def test_target_appears_when_its_task_switches_on(run):
    result, renderer = run
    i = result.task_names.index("goal_U1")
    a = result.activation[:, i]
    on = np.nonzero(a > 0)[0]
    assert result.t[on[0]] == pytest.approx(1.0, abs=0.03)  # switched on at active.start
    colour = task_colors(result)["goal_U1"]
    (marker,) = renderer.task_artists["goal_U1"]

    before = renderer.render(_index(result, 0.5))
    assert not marker.get_visible()
    assert _colour_pixels_near(before, renderer, (1.6, 0.0), colour) == 0

    mid = renderer.render(_index(result, 1.25))  # inserted half-way: drawn, fading in
    assert marker.get_visible() and 0.25 < marker.get_alpha() < 1.0

    after = renderer.render(_index(result, 3.0))
    assert marker.get_visible() and marker.get_alpha() == pytest.approx(1.0)
    assert _colour_pixels_near(after, renderer, (1.6, 0.0), colour) > 20
    assert not np.array_equal(before, after) and not np.array_equal(mid, after)
    # a task on from the start shows its target in the first frame
    first = renderer.render(0)
    assert renderer.task_artists["goal_S1"][0].get_visible()
    assert _colour_pixels_near(first, renderer, (1.0, 1.5), task_colors(result)["goal_S1"]) > 20


def test_avoidance_link_only_while_the_avoidance_task_is_on(run):
    result, renderer = run
    i = result.task_names.index("avoid")
    a = result.activation[:, i]
    assert a[0] == 0.0 and a.max() == 1.0  # the trigger switched it on and the run is not trivial
    (link,) = renderer.task_artists["avoid"]
    renderer.render(0)
    assert not link.get_visible()
    k = int(np.argmax(a))
    renderer.render(k)
    assert link.get_visible()
    # the link joins the robot's controlled point to the obstacle centre
    xs, ys = link.get_data()
    np.testing.assert_allclose([xs[0], ys[0]], result.q[k, 0], atol=1e-12)
    np.testing.assert_allclose([xs[1], ys[1]], result.obstacle_position[k, 0], atol=1e-12)


def test_names_legend_and_time(run):
    result, renderer = run
    k = _index(result, 2.5)
    renderer.render(k)
    assert [lab.get_text() for lab in renderer.labels] == result.robot_names
    for j, lab in enumerate(renderer.labels):  # the names follow the robots
        np.testing.assert_allclose(lab.xy, result.q[k, j], atol=1e-12)
    legend = [t.get_text() for t in renderer.legend.get_texts()]
    for name in result.robot_names + result.task_names + ["obstacle"]:
        assert any(text.startswith(name) for text in legend), (name, legend)
    assert f"t = {result.t[k]:7.2f} s" in renderer.stamp.get_text()
    n_on = int(np.count_nonzero(result.activation[k] > 1e-9))
    assert f"{n_on}/{result.n_tasks} tasks on" in renderer.stamp.get_text()
    # a task that is off is greyed out in the legend
    entry = {t.get_text().split(":")[0]: t for t in renderer.legend.get_texts()}
    renderer.render(0)
    assert entry["goal_U1"].get_alpha() < 0.5 and entry["avoid"].get_alpha() < 0.5
    assert entry["goal_S1"].get_alpha() == 1.0
    renderer.render(_index(result, 3.0))
    assert entry["goal_U1"].get_alpha() == 1.0


def test_a_circle_shared_by_several_tasks_is_shown_while_any_of_them_is_on():
    text = """\
robots:
  - {name: A, model: single_integrator, pose: [1.0, 0.0]}
  - {name: B, model: single_integrator, pose: [-1.0, 0.0]}
tasks:
  - {name: ring_A, kind: circle, robots: A, center: [0, 0], radius: 1.0, level: 1, gain: {type: constant, alpha: 1},
     active: {start: 1.0}}
  - {name: ring_B, kind: circle, robots: B, center: [0, 0], radius: 1.0, level: 1, gain: {type: constant, alpha: 1},
     active: {start: 2.0}}
simulation: {duration: 3.0, control_period: 0.05}
"""
    result = ts.simulate(ts.scenario.parse_scenario(text, source="shared.yaml"))
    renderer = _Renderer(result)
    (circle,) = renderer.task_artists["ring_A"]
    assert renderer.task_artists["ring_B"] == [circle]  # drawn once, for both
    for time, visible in ((0.5, False), (1.5, True), (2.5, True)):
        renderer.render(_index(result, time))
        assert circle.get_visible() is visible, time
    entries = [t.get_text() for t in renderer.legend.get_texts()]
    assert "ring_A, ring_B: circle r = 1 m" in entries


def test_gif_frames_have_the_legend_beside_the_map(run, tmp_path):
    from PIL import Image
    from PIL.GifImagePlugin import GifImageFile

    result, _ = run
    done: list = []
    out = animate_result(result, tmp_path / "a.gif", fps=5, max_frames=8, progress=done.append)
    with Image.open(out) as im:
        assert im.size == (960, 640) and cast(GifImageFile, im).n_frames == 8
        # the shared palette holds the colours of tasks that are off in the last frame
        palette = np.array(cast("list[int]", im.getpalette())[: 3 * 256]).reshape(-1, 3)
    assert result.activation[-1, result.task_names.index("avoid")] == 0.0
    avoid = np.array(to_rgb(task_colors(result)["avoid"])) * 255
    assert np.min(np.max(np.abs(palette - avoid), axis=1)) < 12
    assert done == sorted(done) and done[-1] == 1.0 and len(done) == 8
