"""What ``import teamstack`` loads, and that the public names stay unambiguous.

``import teamstack`` loads the core (the compiled module, tasks, gains,
errors) only; the scenario format (pydantic models), the simulator, the
results, the sweeps (Dask, pyarrow) and the figures (matplotlib) load on
first use of one of their names (module ``__getattr__`` of
``src/teamstack/__init__.py``). Each check runs in a fresh interpreter, since
this test process has imported everything already. No time is asserted here:
the import time is measured in bench/README.md ("Before and after the
redesign").
"""

from __future__ import annotations

import json
import os
import pkgutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

import teamstack as ts

# The directory holding the teamstack this process imported (src/ of a dev build, site-packages
# of an installed one), so the fresh interpreters load the same package.
SRC = Path(ts.__file__).resolve().parents[1]

# Modules `import teamstack` must not load (a prefix matches the module and its submodules).
HEAVY = ("pydantic", "pydantic_core", "matplotlib", "dask", "distributed", "pandas", "pyarrow", "yaml",
         "teamstack.scenario", "teamstack.sweep", "teamstack.viz", "teamstack.sim", "teamstack.results")


def _loaded_after(code: str) -> list[str]:
    """The names in sys.modules after running ``code`` in a fresh interpreter with this teamstack."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json; print(json.dumps(sorted(sys.modules)))"],
                         env=env, capture_output=True, text=True, timeout=120, check=True)
    return list(json.loads(out.stdout.strip().splitlines()[-1]))


def _heavy(modules: list[str]) -> list[str]:
    return [m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY)]


def test_import_teamstack_loads_only_the_core():
    loaded = _loaded_after("import teamstack")
    assert _heavy(loaded) == []
    assert "teamstack._core" in loaded and "teamstack.tasks" in loaded and "teamstack.gains" in loaded


def test_core_use_loads_nothing_heavy():
    """Solving a hierarchy and stepping a controller (the core of a lab loop) needs none of them."""
    code = ("import numpy as np, teamstack as ts\n"
            "r = ts.solve_hierarchy([ts.Level(np.eye(2), np.ones(2))])\n"
            "assert np.allclose(r.qdot, 1.0)\n"
            "ts.tasks, ts.gains, ts.errors, ts.__version__, ts.TeamstackError\n"
            "import teamstack.lab.live\n")
    assert _heavy(_loaded_after(code)) == []


# Modules reading a scenario file must not load: the figures, the sweeps (teamstack.sweep.spec holds the
# sweep: block's model, built only for a file that has one), the simulator and the results, and the
# numerical and data libraries they use.
NOT_FOR_A_SCENARIO = ("matplotlib", "scipy", "dask", "distributed", "pandas", "pyarrow", "tqdm",
                      "teamstack.sweep", "teamstack.viz", "teamstack.sim", "teamstack.results", "teamstack.export",
                      "teamstack.lab", "teamstack.cli")


def _not_for_a_scenario(modules: list[str]) -> list[str]:
    return [m for m in modules if any(m == h or m.startswith(h + ".") for h in NOT_FOR_A_SCENARIO)]


def test_the_scenario_format_loads_on_first_use():
    loaded = _loaded_after("import teamstack as ts\nts.load_scenario('exp1')")
    assert "pydantic" in loaded and "teamstack.scenario.models" in loaded
    assert _not_for_a_scenario(loaded) == []


def test_reading_any_bundled_scenario_loads_nothing_heavy():
    """Every bundled scenario (variants, events, crowds) is read with the scenario package, pydantic and
    PyYAML only: a module set, not a time (the time is in bench/README.md)."""
    code = ("import warnings, teamstack as ts\nwarnings.simplefilter('ignore')\n"
            "names = [n for n, _ in ts.list_scenarios()]\nassert len(names) >= 8, names\n"
            "[ts.load_scenario(n) for n in names]\n"
            "ts.scenario.validate_file(ts.scenario.loader._scenario_dir().joinpath('exp1.yaml'))\n")
    assert _not_for_a_scenario(_loaded_after(code)) == []


def test_the_scenario_check_sees_a_heavy_import(tmp_path):
    """The check can fail: a file with a sweep: block does load teamstack.sweep.spec (its model), and
    importing the plots loads matplotlib."""
    study = Path(__file__).parent / "data" / "sweeps" / "small.yaml"
    assert "sweep:" in study.read_text(encoding="utf-8")
    loaded = _loaded_after(f"import teamstack as ts\nts.load_scenario({str(study)!r})")
    assert "teamstack.sweep.spec" in _not_for_a_scenario(loaded)
    assert "matplotlib" in _not_for_a_scenario(_loaded_after("import teamstack.viz.plots"))


def test_public_names_resolve_to_their_definitions():
    """Every name of __all__ is there (lazily), is the object of its defining module, and dir() lists it."""
    import teamstack.results
    import teamstack.scenario
    import teamstack.sim
    import teamstack.sweep

    for name in ts.__all__:
        assert getattr(ts, name) is not None, name
    assert set(ts.__all__) <= set(dir(ts))
    assert ts.simulate is teamstack.sim.simulate and ts.build_controller is teamstack.sim.build_controller
    assert ts.load_scenario is teamstack.scenario.load_scenario and ts.Scenario is teamstack.scenario.Scenario
    assert ts.SimulationResult is teamstack.results.SimulationResult
    assert ts.load_result is teamstack.results.load_result
    assert ts.sweep is teamstack.sweep and callable(ts.sweep)
    namespace: dict = {}
    exec("from teamstack import *", namespace)
    assert set(ts.__all__) <= set(namespace)
    with pytest.raises(AttributeError, match="no_such_name"):
        ts.no_such_name  # noqa: B018


def test_sweep_functions_are_never_shadowed_by_submodules():
    """ts.sweep.report & co. are the functions even after every submodule of teamstack.sweep is imported
    (importing a submodule sets it as an attribute of its package, which a package __getattr__ cannot
    override): no submodule may carry the name of a public function."""
    import importlib

    import teamstack.sweep as package

    submodules = {m.name for m in pkgutil.iter_modules(package.__path__)}
    for name in submodules:
        importlib.import_module(f"teamstack.sweep.{name}")
    assert not submodules & set(package.__all__)
    for name in package.__all__:
        value = getattr(ts.sweep, name)
        assert callable(value) and not isinstance(value, types.ModuleType), name
    from teamstack.sweep.reporting import report

    assert ts.sweep.report is report


def test_sweep_report_after_its_module_is_imported_reports(tmp_path):
    """The call of docs/sweeps.md: ts.sweep.report(DIR) on a directory that is not a sweep is refused by the
    report function itself (SweepError naming the directory), not a TypeError from calling a module."""
    import teamstack.sweep.reporting  # noqa: F401

    with pytest.raises(ts.SweepError, match="no such directory"):
        ts.sweep.report(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ts.SweepError, match="not a teamstack sweep directory"):
        ts.sweep.report(tmp_path / "empty", figures=False)


def test_the_check_sees_a_heavy_import():
    """The check can fail: importing the scenario package in the child is reported."""
    assert "teamstack.scenario.models" in _heavy(_loaded_after("import teamstack.scenario.loader"))


@pytest.mark.parametrize("module", ["teamstack.sweep.run", "teamstack.sweep.spec", "teamstack.sweep.reporting",
                                    "teamstack.scenario.models", "teamstack.scenario.schema", "teamstack.sim",
                                    "teamstack.results", "teamstack.cli.main", "teamstack.lab.live",
                                    "teamstack.viz.plots", "teamstack.export"])
def test_any_module_imports_first(module):
    """Whatever a program imports first loads (the scenario models and teamstack.sweep.spec import each other's
    building blocks: no order may meet a half-initialised module)."""
    assert module in _loaded_after(f"import {module}")


def test_scenario_building_blocks_do_not_build_the_models():
    """teamstack.sweep.spec uses the format's schema helpers; importing them does not build the models."""
    loaded = _loaded_after("import teamstack.scenario.schema, teamstack.scenario.yamltree")
    assert "teamstack.scenario.models" not in loaded and "teamstack.scenario.loader" not in loaded
