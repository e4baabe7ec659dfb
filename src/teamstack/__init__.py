"""teamstack: strict-priority task-based control of multirobot teams.

Tasks (:mod:`teamstack.tasks`) are stacked on priority levels and solved as a
strict hierarchy (:func:`solve_hierarchy`); gains (:mod:`teamstack.gains`)
prescribe when each task converges (TBG terminal attractors).
"""

import importlib
from typing import TYPE_CHECKING, Any, List

from . import errors
from .errors import (
    CalibrationError,
    ExportError,
    InvalidArgumentError,
    LabError,
    RobotLinkError,
    NumericalError,
    ResultNotFoundError,
    OutputPathError,
    RobotIndexError,
    ScenarioError,
    ScenarioWarning,
    ShapeError,
    SweepError,
    TeamstackError,
    TransitionLimitError,
    UnknownTaskError,
)
from . import _core
from ._core import (
    Controller,
    HierarchyResult,
    HierarchySolver,
    Level,
    LevelReport,
    Path,
    RobotLimits,
    RobotParams,
    SparseQP,
    SparseQPReport,
    StepDiagnostics,
    TaskStatus,
    solve_hierarchy,
)
from . import gains, tasks

if TYPE_CHECKING:  # pragma: no cover - for type checkers; at run time these load on first use (__getattr__)
    from . import sweep
    from .results import GainWindow, SimulationResult, TaskRecord, load_result
    from .scenario import Scenario, list_scenarios, load_scenario
    from .sim.simulate import build_controller, simulate

__version__: str = _core.__version__  # the project version of CMakeLists.txt, compiled into the core

# The scenario format (pydantic models), the simulator, the results and the sweeps (Dask, pyarrow) are
# imported on first use of one of their names, so that `import teamstack` costs what the core costs
# (tests/test_import_cost.py). Name -> the module that defines it.
_LAZY = {
    "GainWindow": "results", "SimulationResult": "results", "TaskRecord": "results", "load_result": "results",
    "Scenario": "scenario", "list_scenarios": "scenario", "load_scenario": "scenario",
    "build_controller": "sim", "simulate": "sim",
}
# Subpackages reachable as attributes (teamstack.sweep is the package, callable: teamstack.sweep(study, out)).
_SUBPACKAGES = frozenset({"cli", "export", "lab", "results", "scenario", "sim", "sweep", "viz"})


def __getattr__(name: str) -> Any:
    if name in _SUBPACKAGES:
        value = importlib.import_module(f"{__name__}.{name}")
    elif name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # once: later lookups do not come here
    return value


def __dir__() -> List[str]:
    return sorted(set(globals()) | set(__all__) | _SUBPACKAGES)


__all__ = [
    "errors",
    "load_scenario",
    "list_scenarios",
    "Scenario",
    "simulate",
    "build_controller",
    "sweep",
    "SimulationResult",
    "TaskRecord",
    "GainWindow",
    "load_result",
    "gains",
    "tasks",
    "Controller",
    "StepDiagnostics",
    "TaskStatus",
    "Level",
    "LevelReport",
    "HierarchyResult",
    "HierarchySolver",
    "Path",
    "RobotLimits",
    "RobotParams",
    "SparseQP",
    "SparseQPReport",
    "solve_hierarchy",
    "TeamstackError",
    "InvalidArgumentError",
    "ShapeError",
    "RobotIndexError",
    "UnknownTaskError",
    "TransitionLimitError",
    "NumericalError",
    "ScenarioError",
    "ResultNotFoundError",
    "ScenarioWarning",
    "SweepError",
    "OutputPathError",
    "CalibrationError",
    "RobotLinkError",
    "LabError",
    "ExportError",
]
