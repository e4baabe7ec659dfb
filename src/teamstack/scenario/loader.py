"""Scenario files: loading, validation and the parsed scenario tree.

A scenario is a YAML file describing a team of planar robots, the obstacles
around them, a strict hierarchy of tasks, edits of that hierarchy at given
times (events) and the simulation settings. The file is read line-aware
(:mod:`~teamstack.scenario.yamltree`), validated against the schema built
from the registries (:mod:`~teamstack.scenario.models`,
:mod:`~teamstack.scenario.registry`; pydantic v2), checked across sections
(robot and obstacle names, expansion of multi-robot tasks, triggers) and
turned into a tree of frozen dataclasses with every default filled in, so the
simulation builds the controller without further checks.

This module holds the entry points (:func:`load_scenario`, :func:`parse_scenario`,
:func:`parse_dict`, :func:`validate_file`, :func:`list_scenarios`); the work is
split by concern: :mod:`~teamstack.scenario.spec` (the parsed tree),
:mod:`~teamstack.scenario.validate` (schema check, robots, obstacles, tasks,
levels), :mod:`~teamstack.scenario.events` (``events:``),
:mod:`~teamstack.scenario.build` (one scenario from its document),
:mod:`~teamstack.scenario.merge` (``variants:``) and
:mod:`~teamstack.scenario.serialize` (``to_dict``, ``with_overrides``).

The file format is documented in ``docs/scenarios.md``. A file may list
``variants`` (other runs with a few changes deep-merged into the base);
:func:`load_scenario` returns the base scenario with
:attr:`Scenario.variants` holding each variant, fully parsed and validated.

Every problem with a file is reported as a single
:class:`~teamstack.errors.ScenarioError` whose message names the file, the
1-based line, the dotted key (``tasks[2].gain.tf``; list indices are
0-based), what was expected and what was given. Nothing else is raised on a
bad file. Questionable but valid settings (a TBG gain too sharp for the
control period) emit a :class:`~teamstack.errors.ScenarioWarning`.
"""

from __future__ import annotations

import copy
import os
import warnings
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..errors import ScenarioError, ScenarioWarning
from .facts import TBG_PEAK  # noqa: F401 - part of this module's namespace (tests/test_defaults.py)
from .merge import _build
from .models import BETWEEN, json_schema
from .registry import PRESETS as _PRESET_REGISTRY, ROBOT_MODELS, TASK_KINDS
from .spec import (BASE_RUN, ActivationSpec, EventSpec, GainSpec, LevelSpec, LimitsSpec, ObstacleSpec,  # noqa: F401
                   RobotSpec, Scenario, SimulationSpec, TaskSpec, TransitionSpec)
from .yamltree import Invalid, Loader, Node, compose, did_you_mean


__all__ = [
    "Scenario",
    "RobotSpec",
    "ObstacleSpec",
    "TaskSpec",
    "GainSpec",
    "ActivationSpec",
    "TransitionSpec",
    "LevelSpec",
    "SimulationSpec",
    "EventSpec",
    "ScenarioWarning",
    "load_scenario",
    "parse_scenario",
    "parse_dict",
    "validate_file",
    "list_scenarios",
    "json_schema",
    "MODELS",
    "PRESETS",
    "TASK_KINDS",
    "BASE_RUN",
    "BETWEEN",
]

MODELS: tuple[str, ...] = ROBOT_MODELS.names()
"""Robot kinematic models (the names of :data:`~teamstack.scenario.registry.ROBOT_MODELS`)."""

PRESETS: dict[str, dict[str, float]] = {e.name: dict(e.meta) for e in _PRESET_REGISTRY}
"""Unicycle presets from the core: wheel geometry and wheel-speed limit, in m and m/s."""


# --------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------


def _scenario_dir() -> Any:
    """The bundled scenarios directory (an importlib.resources Traversable)."""
    return resources.files("teamstack.scenario").joinpath("bundled")


def _bundled_names() -> list[str]:
    try:
        return sorted(p.name[: -len(".yaml")] for p in _scenario_dir().iterdir()
                      if p.name.endswith(".yaml") and p.is_file())
    except (FileNotFoundError, NotADirectoryError):
        return []


def _emit(warn: list[tuple[int | None, str, str]], label: str) -> None:
    for line, key, message in warn:
        warnings.warn(ScenarioWarning(message, path=label, line=line, key=key), stacklevel=4)


def parse_scenario(text: str, *, source: str | None = None, name: str | None = None) -> Scenario:
    """Parse and validate scenario YAML ``text``.

    Parameters
    ----------
    text
        The YAML document.
    source
        Where the text comes from (used in error messages and stored in
        :attr:`Scenario.source`); ``None`` for in-memory text.
    name
        Default scenario name when the document has no ``name`` key
        (default: the stem of ``source``, else ``"scenario"``).

    Raises
    ------
    ScenarioError
        On any problem with the document.
    """
    label = source if source is not None else "<string>"
    default = name or (Path(source).stem if source else "scenario")
    warn: list[tuple[int | None, str, str]] = []
    try:
        scenario = _build(compose(text), default, source, warn)
    except Invalid as exc:
        raise ScenarioError(exc.message, path=label, line=exc.line, key=exc.key) from None
    _emit(warn, label)
    return scenario


def parse_dict(data: Mapping[str, Any], *, source: str | None = None, name: str | None = None,
               label: str | None = None) -> Scenario:
    """Validate a scenario given as plain data (as :meth:`Scenario.to_dict` returns it).

    Errors name ``label`` (default: ``source`` or ``<dict>``) and the dotted
    key; there are no line numbers.
    """
    where = label or source or "<dict>"
    warn: list[tuple[int | None, str, str]] = []
    try:
        root = _from_plain(copy.deepcopy(dict(data)) if isinstance(data, Mapping) else data, "")
        scenario = _build(root, name or (Path(source).stem if source else "scenario"), source, warn)
    except Invalid as exc:
        raise ScenarioError(exc.message, path=where, line=exc.line, key=exc.key) from None
    _emit(warn, where)
    return scenario


def _from_plain(value: Any, key: str) -> Node:
    """A node tree (without lines) for plain data."""
    if isinstance(value, dict):
        children = {k: _from_plain(v, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
        return Node("map", children, None, key, {k: None for k in value})
    if isinstance(value, (list, tuple)):
        return Node("seq", [_from_plain(v, f"{key}[{i}]") for i, v in enumerate(value)], None, key)
    return Node("scalar", value, None, key)


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError("no such file", path=path) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, expected a scenario file (.yaml)", path=path) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})", path=path) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read the file: {exc.strerror or exc}", path=path) from None


def load_scenario(path_or_name: str | os.PathLike[str]) -> Scenario:
    """Load and validate a scenario file or a bundled scenario.

    ``path_or_name`` is a path to a YAML file, or the name of a bundled
    scenario (``load_scenario("exp1")``, see :func:`list_scenarios`). A plain
    name without a directory or ``.yaml``/``.yml`` suffix that is not an
    existing file is looked up among the bundled scenarios.

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable or invalid.
    ScenarioWarning
        (a warning, not an exception) for valid but questionable settings.
    """
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ScenarioError(f"expected a file path or a bundled scenario name, got {path_or_name!r}")
    text_name = os.fspath(path_or_name)
    path = Path(text_name)
    is_plain_name = (isinstance(path_or_name, str) and os.sep not in text_name and "/" not in text_name
                     and path.suffix not in (".yaml", ".yml") and text_name not in ("", ".", ".."))
    if is_plain_name and not path.exists():
        bundled = _bundled_names()
        if text_name not in bundled:
            listed = ", ".join(bundled) if bundled else "none"
            raise ScenarioError(
                f"no such file, and no bundled scenario of that name{did_you_mean(text_name, bundled)} "
                f"(bundled scenarios: {listed})", path=text_name)
        resource = _scenario_dir().joinpath(f"{text_name}.yaml")
        return parse_scenario(resource.read_text(encoding="utf-8"), source=str(resource), name=text_name)
    return parse_scenario(_read(path), source=str(path), name=path.stem)


def validate_file(path: str | os.PathLike[str]) -> Scenario:
    """Validate a scenario file (as :func:`load_scenario`) and return it.

    Used by ``teamstack validate``; raises :class:`ScenarioError` on the first
    problem found.
    """
    return load_scenario(path)


def list_scenarios() -> list[tuple[str, str]]:
    """``(name, description)`` of every bundled scenario, sorted by name.

    The description is read without full validation; a bundled file that
    cannot be parsed is listed with an empty description.
    """
    out: list[tuple[str, str]] = []
    for name in _bundled_names():
        description = ""
        try:
            data = yaml.load(_scenario_dir().joinpath(f"{name}.yaml").read_text(encoding="utf-8"),
                             Loader=Loader)
        except (yaml.YAMLError, OSError, UnicodeDecodeError):
            data = None
        if isinstance(data, dict) and isinstance(data.get("description"), str):
            description = " ".join(data["description"].split())
        out.append((name, description))
    return out
