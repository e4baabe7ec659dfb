"""teamstack: strict-priority task-based control of multirobot teams.

Tasks (:mod:`teamstack.tasks`) are stacked on priority levels and solved as a
strict hierarchy (:func:`solve_hierarchy`); gains (:mod:`teamstack.gains`)
prescribe when each task converges (TBG terminal attractors).
"""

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
from .results import GainWindow, SimulationResult, TaskRecord, load_result
from .scenario import Scenario, list_scenarios, load_scenario
from .sim import build_controller, simulate
from . import sweep  # noqa: E402 - the package, callable: teamstack.sweep(study, out, client=...)

__version__: str = _core.__version__  # the project version of CMakeLists.txt, compiled into the core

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
