"""Runs of a scenario and its variants: Python API, comparison figures, CLI.

Uses the small variant scenario tests/data/scenarios/variants.yaml (one
robot, a TBG goal, a triggered obstacle task; variants change the transition
duration and remove the obstacle task). The simulations are real and short
(500 control steps each).
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import teamstack
from teamstack import cli
from teamstack.sim.variants import BASE_RUN, find_runs, run_line, run_variants, select_runs
from teamstack.errors import ScenarioError
from teamstack.viz.plots import COMPARISON_PANELS, plot_comparison
from teamstack.results import SimulationResult, load_result
from teamstack.results.output import MANIFEST
from teamstack.scenario import ScenarioWarning, load_scenario

SCENARIO = Path(__file__).parent / "data" / "scenarios" / "variants.yaml"
MINIMAL = Path(__file__).parent / "data" / "scenarios" / "minimal.yaml"
RUNS = ["base", "no_avoid", "fast", "slow"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_ok(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000, path


def _ramp_time(result: SimulationResult, task: str) -> float:
    """Time the activation of ``task`` takes from 0 to its first maximum."""
    a = result.activation[:, result.task_names.index(task)]
    k0 = int(np.nonzero(a > 1e-9)[0][0]) - 1
    k1 = int(np.argmax(a >= a.max() - 1e-9))
    return float(result.t[k1] - result.t[k0])


def _straight_line_clearance() -> float:
    """Distance from the obstacle to the segment start -> target, less the safety distance [m]."""
    s = load_scenario(SCENARIO)
    (o,) = s.obstacles
    start = np.asarray(s.robots[0].pose[:2], dtype=float)
    target = np.asarray(next(t for t in s.tasks if t.name == "reach").params["target"], dtype=float)
    p, d = np.asarray(o.position, dtype=float) - start, target - start
    foot = start + np.clip(p @ d / (d @ d), 0.0, 1.0) * d
    return float(np.linalg.norm(np.asarray(o.position) - foot) - o.safety_distance)


@pytest.fixture(scope="module")
def results() -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        return run_variants(SCENARIO)


def test_select_runs() -> None:
    s = load_scenario(SCENARIO)
    assert [n for n, _ in select_runs(s)] == RUNS
    assert [n for n, _ in select_runs(s, ["slow", "no_avoid"])] == ["base", "no_avoid", "slow"]  # file order
    assert [n for n, _ in select_runs(s, ["base"])] == ["base"]
    runs = dict(select_runs(SCENARIO))
    assert runs["base"].name == "variants_small" and runs["fast"].name == "variants_small/fast"
    with pytest.raises(ScenarioError, match=r"no variant 'fats'; did you mean 'fast'\?"):
        select_runs(s, ["fats"])
    with pytest.raises(ScenarioError, match="has no variants"):
        select_runs(MINIMAL, ["fast"])
    assert [n for n, _ in select_runs(MINIMAL)] == ["base"]


def test_run_variants(results: dict) -> None:
    assert list(results) == RUNS
    assert all(isinstance(r, SimulationResult) for r in results.values())
    # the variant without the obstacle task really has no obstacle task...
    assert results["no_avoid"].task_names == ["reach"]
    assert "avoid" not in results["no_avoid"].summary["tasks"]
    for name in ("base", "fast", "slow"):
        assert results[name].task_names == ["avoid", "reach"]
    # ... and goes through the safety distance, which the base run keeps: alone, the goal
    # task drives the single integrator along the straight line to its target, whose
    # distance to the obstacle gives the clearance in closed form
    clearance = {n: r.summary["obstacles"]["O1"]["min_clearance"] for n, r in results.items()}
    assert clearance["no_avoid"] == pytest.approx(_straight_line_clearance(), abs=1e-3)
    assert clearance["no_avoid"] < 0.0 < clearance["base"]
    # the transition durations reach the controller (base 0.2 s, fast 0.05 s, slow 0.5 s)
    for name, duration in [("base", 0.2), ("fast", 0.05), ("slow", 0.5)]:
        assert _ramp_time(results[name], "avoid") == pytest.approx(duration, abs=0.011), name
    # the smooth runs' commanded velocities change by far less per step than 0.1 m/s
    assert max(r.summary["max_velocity_jump"]["value"] for r in results.values()) < 0.1
    assert results["fast"].scenario["name"] == "variants_small/fast"
    # runs are simulated independently: the goal's closed-form residual is the same
    res = {n: r.summary["tasks"]["reach"]["residual"] for n, r in results.items()}
    assert len({round(v, 12) for v in res.values()}) == 1


def test_run_variants_progress_and_names() -> None:
    seen: list[Any] = []
    out = run_variants(SCENARIO, names=["fast"], progress=seen.append)
    assert list(out) == ["base", "fast"]
    assert seen and all(0.0 <= f <= 1.0 for f in seen) and seen == sorted(seen)
    assert seen[-1] == pytest.approx(1.0)
    # returning False stops the current run and skips the others
    out = run_variants(SCENARIO, progress=lambda f: False)
    assert list(out) == ["base"]


def found(pattern: str, text: str) -> str:
    """The first group of the first match of ``pattern`` in ``text`` (which must match)."""
    m = re.search(pattern, text)
    assert m is not None, (pattern, text)
    return m.group(1)


def test_run_line(results: dict) -> None:
    line = run_line("no_avoid", results["no_avoid"].summary, width=10)
    assert line.startswith("no_avoid    max velocity jump ")
    summary = results["no_avoid"].summary
    assert "reach: |e(tf)|" in line and "vs residual" in line
    # the line shows the run's numbers, to three digits: the clearance of the closed form
    # above, the error at t_f of the summary
    shown = float(found(r"min clearance ([-+0-9.e]+) m", line))
    assert shown == pytest.approx(_straight_line_clearance(), abs=2e-3)
    shown = float(found(r"\|e\(tf\)\| ([-+0-9.e]+) ", line))
    assert shown == pytest.approx(summary["tasks"]["reach"]["error_at_tf"], rel=5e-3)
    several = {"max_velocity_jump": {"value": 0.5, "robot": "R1", "time": 1.0},
               "tasks": {"a": {"tf": 2.0, "error_at_tf": 0.1, "residual": 0.1, "error_at_tf_over_residual": 1.0},
                         "b": {"tf": 2.0, "error_at_tf": 0.3, "residual": 0.1, "error_at_tf_over_residual": 3.0},
                         "c": {"tf": None}},
               "obstacles": {}}
    assert run_line("x", several) == ("x  max velocity jump 0.5 m/s (R1, t = 1.00 s); "
                                      "2 TBG tasks: |e(tf)|/residual 1.00..3.00 (worst b)")


def test_plot_comparison(results: dict, tmp_path: Path) -> None:
    paths = plot_comparison(results, tmp_path / "cmp", formats=["png"])
    assert [p.name for p in paths] == [f"{n}.png" for n in COMPARISON_PANELS]
    for p in paths:
        _png_ok(p)
    assert [p.name for p in (tmp_path / "cmp").iterdir() if p.name.startswith(".")] == [MANIFEST]
    # from directories too, and with a task missing from every run but one
    for name in ("base", "no_avoid"):
        results[name].save(tmp_path / name)
    paths = plot_comparison({n: tmp_path / n for n in ("base", "no_avoid")}, tmp_path / "two", formats=("png", "pdf"))
    assert len(paths) == 2 * len(COMPARISON_PANELS) and all(p.stat().st_size > 3000 for p in paths)
    with pytest.raises(teamstack.InvalidArgumentError, match="non-empty dict"):
        plot_comparison({}, tmp_path / "none")
    with pytest.raises(teamstack.InvalidArgumentError, match="valid formats"):
        plot_comparison(results, tmp_path / "bad", formats=["bmpx"])


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------


def test_cli_run_variants_layout(tmp_path: Path, capsys) -> None:
    out = tmp_path / "runs"
    assert cli.main(["run", str(SCENARIO), "--out", str(out), "--no-plot", "--csv"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].startswith("variants_small: 4 runs (base, no_avoid, fast, slow)")
    lines = [ln.strip() for ln in text[1:5]]
    assert [ln.split()[0] for ln in lines] == RUNS
    for ln in lines:
        assert "max velocity jump" in ln and "reach: |e(tf)|" in ln and "min clearance" in ln
    assert text[-1].startswith(f"wrote {out}")
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [MANIFEST, "no_avoid", "fast", "slow", "summary.json", "trajectory.npz", "trajectory.csv"])
    assert find_runs(out) == {"base": out, "no_avoid": out / "no_avoid", "fast": out / "fast", "slow": out / "slow"}
    assert load_result(out / "no_avoid").task_names == ["reach"]
    assert load_result(out).task_names == ["avoid", "reach"]
    doc = json.loads((out / "fast" / "summary.json").read_text())
    assert doc["meta"]["scenario"]["name"] == "variants_small/fast"
    assert [v["name"] for v in json.loads((out / "summary.json").read_text())["meta"]["scenario"]["variants"]] == \
        ["no_avoid", "fast", "slow"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary directory left


def test_cli_plot_redraws_the_comparison(results: dict, tmp_path: Path, capsys) -> None:
    out = tmp_path / "runs"
    results["base"].save(out)
    results["no_avoid"].save(out / "no_avoid")
    assert cli.main(["plot", str(out), "--format", "png"]) == 0
    assert "2 runs (base, no_avoid) and their comparison" in capsys.readouterr().out
    for n in COMPARISON_PANELS:
        _png_ok(out / f"{n}.png")
    _png_ok(out / "overview.png")
    _png_ok(out / "no_avoid" / "birdseye.png")
    assert not (out / "no_avoid" / "compare_birdseye.png").exists()


def test_cli_plot_out_keeps_the_layout(results: dict, tmp_path: Path, monkeypatch) -> None:
    import teamstack.viz.plots

    out = tmp_path / "runs"
    results["base"].save(out)
    results["fast"].save(out / "fast")
    calls = []
    monkeypatch.setattr(teamstack.viz.plots, "plot_result",
                        lambda r, out_dir=None, **k: calls.append((r.scenario["name"], Path(out_dir))) or [])  # type: ignore[func-returns-value]
    monkeypatch.setattr(teamstack.viz.plots, "plot_comparison",
                        lambda rs, out_dir, **k: calls.append((tuple(rs), Path(out_dir))) or [])  # type: ignore[func-returns-value]
    other = tmp_path / "figs"
    assert cli.main(["plot", str(out), "--out", str(other)]) == 0
    assert calls == [("variants_small", other), ("variants_small/fast", other / "fast"),
                     (("base", "fast"), other)]


def test_cli_run_selected_variant_with_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    assert cli.main(["run", str(SCENARIO), "--out", str(out), "--variant", "no_avoid", "--format", "png",
                     "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["no_avoid"]
    for n in COMPARISON_PANELS + ("birdseye", "velocities", "errors", "activations"):
        _png_ok(out / f"{n}.png")
    _png_ok(out / "no_avoid" / "velocities.png")
    assert not list(out.glob("*.pdf"))
    assert load_result(out / "no_avoid").task_names == ["reach"]


def test_cli_run_unknown_variant(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    assert cli.main(["run", str(SCENARIO), "--out", str(out), "--variant", "fats"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("teamstack: error:") and "did you mean 'fast'?" in err
    assert cli.main(["run", str(MINIMAL), "--out", str(out), "--variant", "fast"]) == 2
    assert "has no variants" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where", ["simulate", "compare"])
def test_cli_run_variants_is_atomic(tmp_path: Path, monkeypatch, where: str) -> None:
    """A failure or Ctrl-C in any run, or in the comparison, leaves nothing."""
    import teamstack.viz.plots

    out = tmp_path / "r"
    teamstack.simulate(SCENARIO).save(out)  # a previous result...
    (out / "old.txt").write_text("the user's")  # ...with a file of the user's added
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    if where == "simulate":
        real = teamstack.simulate
        calls = []

        def simulate(scenario, *, progress=None):
            calls.append(scenario.name)
            if len(calls) == 3:
                raise KeyboardInterrupt
            return real(scenario, progress=progress)

        monkeypatch.setattr(teamstack, "simulate", simulate)
    else:
        monkeypatch.setattr(teamstack.viz.plots, "plot_result", lambda *a, **k: [])

        def fail(*a, **k):
            raise KeyboardInterrupt

        monkeypatch.setattr(teamstack.viz.plots, "plot_comparison", fail)
    assert cli.main(["run", str(SCENARIO), "--out", str(out), "--quiet"]) == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no temporary directory left
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the previous result is untouched


def test_find_runs_without_base(results: dict, tmp_path: Path, capsys) -> None:
    """A directory holding only run subdirectories is compared too."""
    for name in ("fast", "slow"):
        results[name].save(tmp_path / "d" / name)
    assert find_runs(tmp_path / "d") == {"fast": tmp_path / "d" / "fast", "slow": tmp_path / "d" / "slow"}
    from teamstack.viz.plots import fig_comparison_activations

    fig = fig_comparison_activations({"fast": results["fast"], "slow": results["slow"]})
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 1  # only 'avoid' varies
    assert find_runs(tmp_path / "nothing") == {}
    assert BASE_RUN == "base"
