"""The ``sweep:`` block: which scenario keys vary, how they are sampled, how many runs.

A study is a scenario plus a sweep definition. It is written either as a
``sweep:`` block inside a scenario file, or as a small study file that names
its scenario (a path relative to the study file, or a bundled name)::

    scenario: exp1
    sweep:
      runs: 1000
      seed: 2024
      parameters:
        robots.*.pose: {sampler: perturb, std: [0.05, 0.05, 0.1], clip: [0.1, 0.1, 0.2]}
        obstacles.O1.position: {sampler: perturb, half_width: [0.05, 0.05]}

Keys are scenario paths (``robots.R1.pose``, ``tasks.goal_R1.gain.tf``,
``obstacles.O1.position``, ``simulation.control_period``); ``*`` in the name
position stands for every robot, obstacle or task. The format is documented
in ``docs/sweeps.md``.

:func:`plan_runs` draws every run's values up front from one base seed
(``numpy.random.SeedSequence(seed).spawn(runs)``, one child per run), so
what a run simulates depends only on its run id, never on the number of
workers or the order in which runs finish.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Dict, Iterable, List, Literal, Optional, Tuple, Union, get_args

import numpy as np
import yaml
from pydantic import BeforeValidator, Field, ValidationError, WithJsonSchema, model_validator
from pydantic_core import PydanticCustomError

from ..errors import ScenarioError
from ..scenario.schema import ERROR_TYPE, Meta, Section, check_number, error, integer, number
from ..scenario.yamltree import describe, did_you_mean

if TYPE_CHECKING:  # pragma: no cover
    from ..scenario.loader import Scenario

__all__ = [
    "SweepSpec",
    "Study",
    "RunSpec",
    "SAMPLERS",
    "load_study",
    "parse_sweep",
    "plan_runs",
    "parameter_columns",
    "flatten_value",
    "bundled_studies",
]

Number = Union[int, float]


def _numbers(v: Any, what: str) -> Any:
    """A finite number or a non-empty list of finite numbers (the schema's own checks)."""
    if isinstance(v, list):
        if not v:
            raise error(f"expected {what}: a number or a list of numbers, got an empty list")
        for i, item in enumerate(v):
            try:
                check_number(item)
            except PydanticCustomError as exc:
                raise error(exc.context["message"], i) from None  # type: ignore[index]
        return v
    check_number(v)
    return v


Numbers = Union[float, List[float]]


def numbers(what: str, description: str) -> Meta:
    """A number or a list of numbers (one per element of a list value): ``Annotated[Numbers, numbers(...)]``."""
    return Meta(BeforeValidator(lambda v: _numbers(v, what)), Field(description=description))


Value = Annotated[Any, WithJsonSchema({"description": "a value of the swept key (number, list, string)"})]


def _values(v: Any) -> Any:
    if not isinstance(v, list) or not v:
        raise error(f"expected a non-empty list of values, got {describe(v)}")
    return v


Values = Annotated[List[Value], BeforeValidator(_values), Field(description="the values, in order")]


class _Sampler(Section):
    expect = "a sampler {sampler: ..., ...}"


class Constant(_Sampler):
    """The same value in every run."""

    what = "a constant sampler"
    sampler: Literal["constant"]
    value: Value


class Choice(_Sampler):
    """One of ``values`` drawn at random per run (``weights`` optional, normalised)."""

    what = "a choice sampler"
    sampler: Literal["choice"]
    values: Values
    weights: Annotated[Optional[List[float]], Field(description="relative weights (>= 0), one per value")] = None

    @model_validator(mode="after")
    def _weights(self) -> "Choice":
        if self.weights is not None:
            for i, w in enumerate(self.weights):
                if not (math.isfinite(w) and w >= 0):
                    raise error(f"expected a weight >= 0, got {w:g}", "weights", i)
            if len(self.weights) != len(self.values):
                raise error(f"expected one weight per value ({len(self.values)}), got {len(self.weights)}",
                            "weights")
            if not sum(self.weights) > 0:
                raise error("expected at least one weight > 0", "weights")
        return self


class Sequence(_Sampler):
    """``values[run % len(values)]``: run 0 takes the first value, run 1 the second, ..."""

    what = "a sequence sampler"
    sampler: Literal["sequence"]
    values: Values


class Grid(_Sampler):
    """All combinations of the grid parameters (a full factorial), in turn."""

    what = "a grid sampler"
    sampler: Literal["grid"]
    values: Values


def _as_vector(v: Any) -> np.ndarray:
    return np.atleast_1d(np.asarray(v, dtype=float))


def _same_length(*pairs: Tuple[str, Any]) -> None:
    lengths = {name: np.size(v) for name, v in pairs if v is not None and not np.isscalar(v)}
    if len(set(lengths.values())) > 1:
        first = next(iter(lengths))
        raise error("expected lists of the same length, got " +
                    ", ".join(f"{k}: {n}" for k, n in lengths.items()), list(lengths)[-1] if first else first)


class Uniform(_Sampler):
    """Uniform on [low, high] (element by element for lists)."""

    what = "a uniform sampler"
    sampler: Literal["uniform"]
    low: Annotated[Numbers, numbers("low", "lower bound(s)")]
    high: Annotated[Numbers, numbers("high", "upper bound(s)")]

    @model_validator(mode="after")
    def _check(self) -> "Uniform":
        _same_length(("low", self.low), ("high", self.high))
        if np.any(_as_vector(self.high) < _as_vector(self.low)):
            raise error(f"expected high >= low, got low = {self.low}, high = {self.high}", "high")
        return self


class Normal(_Sampler):
    """Normal(mean, std), clipped to [low, high] when given."""

    what = "a normal sampler"
    sampler: Literal["normal"]
    mean: Annotated[Numbers, numbers("mean", "mean(s)")]
    std: Annotated[Numbers, numbers("std", "standard deviation(s), >= 0")]
    low: Optional[Annotated[Numbers, numbers("low", "clip below (optional)")]] = None
    high: Optional[Annotated[Numbers, numbers("high", "clip above (optional)")]] = None

    @model_validator(mode="after")
    def _check(self) -> "Normal":
        _same_length(("mean", self.mean), ("std", self.std), ("low", self.low), ("high", self.high))
        if np.any(_as_vector(self.std) < 0):
            raise error(f"expected std >= 0, got {self.std}", "std")
        if self.low is not None and self.high is not None and np.any(_as_vector(self.high) < _as_vector(self.low)):
            raise error(f"expected high >= low, got low = {self.low}, high = {self.high}", "high")
        return self


class Perturb(_Sampler):
    """The scenario's own value plus a random offset: normal (``std``, clipped
    to ±``clip`` when given) or uniform on ±``half_width``. Meant for initial
    poses (``[dx, dy, dtheta]``) and positions; the offset has one entry per
    perturbed element (the first ones of the value)."""

    what = "a perturb sampler"
    sampler: Literal["perturb"]
    std: Optional[Annotated[Numbers, numbers("std", "standard deviation(s) of a normal offset, >= 0")]] = None
    clip: Optional[Annotated[Numbers, numbers("clip", "largest offset(s) of a normal offset, >= 0")]] = None
    half_width: Optional[Annotated[Numbers, numbers("half_width", "half width(s) of a uniform offset, >= 0")]] = None

    @model_validator(mode="after")
    def _check(self) -> "Perturb":
        if (self.std is None) == (self.half_width is None):
            raise error("expected exactly one of std (normal offsets) and half_width (uniform offsets)")
        if self.clip is not None and self.std is None:
            raise error("clip goes with std (normal offsets), not with half_width", "clip")
        for name in ("std", "clip", "half_width"):
            v = getattr(self, name)
            if v is not None and np.any(_as_vector(v) < 0):
                raise error(f"expected {name} >= 0, got {v}", name)
        _same_length(("std", self.std), ("clip", self.clip))
        return self


_SAMPLER_MODELS = (Constant, Choice, Sequence, Grid, Uniform, Normal, Perturb)
SAMPLERS: Tuple[str, ...] = tuple(get_args(m.model_fields["sampler"].annotation)[0] for m in _SAMPLER_MODELS)
"""The sampler names of the ``sweep:`` block."""


def _sampler_tag(v: Any) -> Any:
    if not isinstance(v, dict):
        raise error(f"expected a sampler (a mapping {{sampler: ..., ...}}), got {describe(v)}")
    if "sampler" not in v:
        raise error(f"missing required key 'sampler' (samplers: {', '.join(SAMPLERS)})", "sampler")
    t = v["sampler"]
    if not isinstance(t, str) or t not in SAMPLERS:
        raise error(f"unknown sampler {t!r}{did_you_mean(t, SAMPLERS)} (samplers: {', '.join(SAMPLERS)})",
                    "sampler")
    return v


Sampler = Annotated[Union[Constant, Choice, Sequence, Grid, Uniform, Normal, Perturb],  # the _SAMPLER_MODELS
                    Field(discriminator="sampler"), BeforeValidator(_sampler_tag)]

DEFAULT_RESIDUAL_RATIO_MAX = 2.0
"""A TBG task has arrived at t_f when its error there is at most this many δ-residuals."""


class Success(Section):
    """When a run counts as a success (see ``docs/sweeps.md``)."""

    what = "the success criteria"
    residual_ratio_max: Annotated[float, number("a TBG task has arrived when |e(tf)| <= this many delta-residuals",
                               gt=0.0)] = DEFAULT_RESIDUAL_RATIO_MAX
    min_clearance: Annotated[float, number("an obstacle is cleared when the smallest distance minus d_s is >= this",
                          unit="m")] = 0.0


def _parameters(v: Any) -> Any:
    if not isinstance(v, dict):
        raise error(f"expected a mapping of scenario paths to samplers, got {describe(v)}")
    for k in v:
        if not isinstance(k, str) or not k.strip():
            raise error(f"expected a scenario path such as 'tasks.goal_R1.gain.tf', got {k!r}", k)
    return v


class SweepSpec(Section):
    """The validated ``sweep:`` block (docs/sweeps.md)."""

    what = "a sweep"
    runs: Optional[Annotated[int, integer("number of runs (default: the grid size or the longest sequence)",
                                          ge=1, le=10_000_000)]] = None
    seed: Optional[Annotated[int, integer("base seed of the runs' random values (default: simulation.seed)",
                                          ge=0)]] = None
    parameters: Annotated[Dict[str, Sampler], BeforeValidator(_parameters),
                          Field(description="scenario path -> sampler, e.g. robots.R1.pose, "
                                            "tasks.goal_R1.gain.tf; * for every robot/obstacle/task")] = {}
    success: Success = Success()
    description: str = ""

    @model_validator(mode="after")
    def _runs(self) -> "SweepSpec":
        random = [p for p, s in self.parameters.items() if isinstance(s, (Choice, Uniform, Normal, Perturb))]
        if self.runs is None and random:
            raise error(f"runs: required with random samplers ({', '.join(random)})")
        return self

    def grid_size(self) -> int:
        return math.prod(len(s.values) for s in self.parameters.values() if isinstance(s, Grid))

    @property
    def n_runs(self) -> int:
        """``runs``, by default the grid size or the longest sequence, whichever is larger."""
        if self.runs is not None:
            return self.runs
        seqs = [len(s.values) for s in self.parameters.values() if isinstance(s, Sequence)]
        return max([self.grid_size(), *seqs])


# --------------------------------------------------------------------------
# paths
# --------------------------------------------------------------------------

_COLLECTIONS = ("robots", "obstacles", "tasks")
_SECTIONS = ("robots", "obstacles", "tasks", "simulation", "levels")


def _suggest(word: str, choices: Iterable[str]) -> str:
    return did_you_mean(word, list(choices))


def _names(scenario: Scenario, section: str) -> List[str]:
    return [item.name for item in getattr(scenario, section)]


def expand_path(scenario: Scenario, path: str) -> List[str]:
    """``robots.*.pose`` -> ``[robots.R1.pose, robots.R2.pose, ...]``; other paths unchanged.

    Raises ValueError naming the path for an unknown section or name.
    """
    parts = path.split(".")
    if len(parts) < 2 or parts[0] not in _SECTIONS:
        raise ValueError(f"unknown path {path!r}: expected it to start with one of "
                         f"{', '.join(_SECTIONS)}{_suggest(parts[0], _SECTIONS)}")
    if parts[0] in _COLLECTIONS:
        if len(parts) < 3:
            raise ValueError(f"path {path!r}: expected {parts[0]}.<name>.<key>")
        names = _names(scenario, parts[0])
        if parts[1] == "*":
            return [".".join([parts[0], n, *parts[2:]]) for n in names]
        if parts[1] not in names:
            raise ValueError(f"path {path!r}: no {parts[0][:-1]} named {parts[1]!r}"
                             f"{_suggest(parts[1], names)} ({parts[0]}: {', '.join(names)})")
    return [path]


def base_value(scenario: Scenario, path: str) -> Any:
    """The scenario's current value at ``path``, read from :meth:`Scenario.to_dict`
    (named entries of lists by their name, levels by their number; plain Python)."""
    doc: Any = scenario.to_dict()
    node = doc
    walked: List[str] = []
    parts = path.split(".")
    for key in parts:
        if isinstance(node, list):
            names = [str(item.get("name", item.get("level"))) for item in node if isinstance(item, dict)]
            if key not in names:
                raise ValueError(f"path {path!r}: no entry {key!r} in {'.'.join(walked)}{_suggest(key, names)} "
                                 f"({', '.join(names)})")
            node = node[names.index(key)]
        elif isinstance(node, dict):
            if key not in node and key.isdigit() and int(key) in node:
                key_any: Any = int(key)
            elif key not in node and isinstance(node.get("params"), dict) and key in node["params"]:
                node, key_any = node["params"], key  # kind parameters (target, center, ...) of a parsed task
            else:
                key_any = key
            if key_any not in node:
                choices = [str(k) for k in node if k != "params"] + [str(k) for k in node.get("params") or {}]
                raise ValueError(f"path {path!r}: unknown key {key!r} in {'.'.join(walked) or 'a scenario'}"
                                 f"{_suggest(key, choices)} (keys: {', '.join(choices)})")
            node = node[key_any]
        else:
            raise ValueError(f"path {path!r}: {'.'.join(walked)} is a value ({node!r}), nothing below it")
        walked.append(key)
    if parts[0] == "robots" and parts[2:] == ["pose"]:
        robot = next(r for r in scenario.robots if r.name == parts[1])
        if robot.model == "single_integrator":
            node = list(node)[:2]  # a single integrator's pose is written [x, y]
    return node


# --------------------------------------------------------------------------
# the study
# --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run: its id, its seed and the values it sets (scenario path -> value)."""

    run: int
    seed: int
    overrides: Dict[str, Any]


@dataclasses.dataclass(frozen=True)
class Study:
    """A scenario and the sweep over it."""

    name: str
    scenario: Any
    sweep: SweepSpec
    source: Optional[str] = None
    #: parameter paths after ``*`` expansion, in file order, with their sampler
    parameters: Tuple[Tuple[str, Any], ...] = ()

    @property
    def n_runs(self) -> int:
        return self.sweep.n_runs

    @property
    def base_seed(self) -> int:
        return self.sweep.seed if self.sweep.seed is not None else int(self.scenario.simulation.seed)

    def definition(self) -> Dict[str, Any]:
        """The sweep block as plain data (what ``sweep.json`` stores)."""
        return self.sweep.model_dump(mode="json")

    def fingerprint(self) -> str:
        """A hash of everything that decides the runs' results (scenario and sweep)."""
        scen = self.scenario.to_dict()
        scen.pop("source", None)
        blob = json.dumps({"scenario": scen, "sweep": self.definition()}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()

    def plan(self) -> List[RunSpec]:
        return plan_runs(self)


def _yaml_loader():
    try:  # the scenario loader's YAML dialect (floats such as 1e-3 read as numbers)
        from ..scenario.loader import _Loader  # type: ignore[attr-defined]
        return _Loader
    except ImportError:  # pragma: no cover - loader without it
        return yaml.SafeLoader


def _line_of(text: str, loc: Tuple[Any, ...]) -> Optional[int]:
    """1-based line of the YAML node at ``loc`` (a pydantic error location) in ``text``."""
    try:
        node = yaml.compose(text, Loader=_yaml_loader())
    except yaml.YAMLError:
        return None
    line = None
    for key in loc:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if k.value == str(key):
                    line, node = k.start_mark.line + 1, v
                    break
            else:
                return line if line is not None else node.start_mark.line + 1
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
            line = node.start_mark.line + 1
        else:
            break
    return line


def _key(loc: Tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _error_from(exc: ValidationError, *, text: str, prefix: Tuple[Any, ...], source: Optional[str]) -> ScenarioError:
    """The first error of the sweep block as a ScenarioError at its file line."""
    err = exc.errors()[0]
    # a tagged union puts the chosen sampler in the location: drop it
    loc = tuple(p for p in err["loc"] if p not in SAMPLERS)
    if err["type"] == ERROR_TYPE:
        ctx = err.get("ctx") or {}
        loc += tuple(ctx.get("at", ()))
        msg = ctx["message"]
    else:
        msg = f"{err['msg'][:1].lower()}{err['msg'][1:]}, got {describe(err.get('input'))}"
    full = prefix + loc
    return ScenarioError(msg, path=source or "<string>", line=_line_of(text, full), key=_key(full))


def parse_sweep(data: Any, scenario: Scenario, *, text: str = "", source: Optional[str] = None,
                prefix: Tuple[Any, ...] = ("sweep",), name: Optional[str] = None) -> Study:
    """Validate a ``sweep:`` mapping against ``scenario`` and return the :class:`Study`.

    Raises :class:`~teamstack.errors.ScenarioError` with the file, line and
    key of the first problem (unknown sampler, key or path get a suggestion).
    """
    where = source or "<string>"
    if not isinstance(data, dict):
        raise ScenarioError(f"expected a mapping (runs, seed, parameters, success), got {data!r}",
                            path=where, line=_line_of(text, prefix), key=_key(prefix))
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise _error_from(exc, text=text, prefix=prefix, source=source) from None
    expanded: List[Tuple[str, Any]] = []
    seen: Dict[str, str] = {}
    for path, sampler in spec.parameters.items():
        loc = prefix + ("parameters", path)
        try:
            paths = expand_path(scenario, path)
            for p in paths:
                base = base_value(scenario, p)
                if isinstance(sampler, Perturb):
                    _perturb_shape(sampler, base, p)
        except ValueError as exc:
            raise ScenarioError(str(exc), path=where, line=_line_of(text, loc), key=_key(loc)) from None
        for p in paths:
            if p in seen:
                raise ScenarioError(f"path {p!r} is swept twice (also by {seen[p]!r})", path=where,
                                    line=_line_of(text, loc), key=_key(loc))
            seen[p] = path
            expanded.append((p, sampler))
    study = Study(name=name or scenario.name, scenario=scenario, sweep=spec, source=source,
                  parameters=tuple(expanded))
    _check_values(study, text=text, prefix=prefix, where=where)
    return study


def _perturb_shape(sampler: Perturb, base: Any, path: str) -> None:
    offset = sampler.std if sampler.std is not None else sampler.half_width
    assert offset is not None  # exactly one of the two (Perturb)
    width = np.size(offset)
    if not isinstance(base, (list, tuple, int, float)) or isinstance(base, bool):
        raise ValueError(f"path {path!r}: perturb needs a number or a list of numbers, the scenario has {base!r}")
    n = len(base) if isinstance(base, (list, tuple)) else 1
    if width > n:
        raise ValueError(f"path {path!r}: {width} offsets for a value of {n} element(s) ({base!r})")


def _check_values(study: Study, *, text: str, prefix: Tuple[Any, ...], where: str) -> None:
    """Apply the first run's values once, so an unknown path or a value of the
    wrong kind is reported now, with its line, rather than by every run."""
    from .overrides import apply_overrides

    runs = plan_runs(study, limit=1)
    if not runs:
        return
    for path, value in runs[0].overrides.items():
        if path == "simulation.seed":
            continue
        try:
            apply_overrides(study.scenario, {path: value})
        except ScenarioError as exc:
            loc = prefix + ("parameters", _written_path(study, path))
            raise ScenarioError(f"{path} = {value!r}: {exc.message}", path=where,
                                line=_line_of(text, loc), key=_key(loc)) from None


def _written_path(study: Study, path: str) -> str:
    """The key as written in the file for an expanded path."""
    for written in study.sweep.parameters:
        if written == path:
            return written
        parts, wparts = path.split("."), written.split(".")
        if len(parts) == len(wparts) and all(w in ("*", p) for p, w in zip(parts, wparts)):
            return written
    return path


# --------------------------------------------------------------------------
# drawing the runs
# --------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def _shape_like(draw: np.ndarray, template: Any) -> Any:
    """A scalar for scalar parameters, a list for list parameters."""
    if np.isscalar(template) or np.ndim(template) == 0:
        return float(draw.reshape(-1)[0]) if draw.size == 1 else [float(x) for x in draw]
    return [float(x) for x in draw]


def _draw(sampler: Any, rng: np.random.Generator, base: Any) -> Any:
    if isinstance(sampler, Choice):
        p = None
        if sampler.weights is not None:
            w = np.asarray(sampler.weights, dtype=float)
            p = w / w.sum()
        return _plain(sampler.values[int(rng.choice(len(sampler.values), p=p))])
    if isinstance(sampler, Uniform):
        low, high = np.broadcast_arrays(_as_vector(sampler.low), _as_vector(sampler.high))
        tmpl = sampler.low if np.ndim(sampler.low) else sampler.high
        return _shape_like(rng.uniform(low, high), tmpl)
    if isinstance(sampler, Normal):
        mean, std = np.broadcast_arrays(_as_vector(sampler.mean), _as_vector(sampler.std))
        x = mean + std * rng.standard_normal(mean.shape)
        if sampler.low is not None or sampler.high is not None:
            x = np.clip(x, -np.inf if sampler.low is None else _as_vector(sampler.low),
                        np.inf if sampler.high is None else _as_vector(sampler.high))
        tmpl = next((v for v in (sampler.mean, sampler.std) if np.ndim(v)), sampler.mean)
        return _shape_like(x, tmpl)
    if isinstance(sampler, Perturb):
        b = np.atleast_1d(np.asarray(base, dtype=float)).copy()
        if sampler.std is not None:
            std = _as_vector(sampler.std)
            off = std * rng.standard_normal(std.shape)
            if sampler.clip is not None:
                clip = np.broadcast_to(_as_vector(sampler.clip), off.shape)
                off = np.clip(off, -clip, clip)
        else:
            hw = _as_vector(sampler.half_width)
            off = rng.uniform(-hw, hw)
        b[: off.size] += off
        return float(b[0]) if np.ndim(base) == 0 else [float(x) for x in b]
    raise AssertionError(sampler)  # pragma: no cover


def run_seeds(base_seed: int, n: int) -> List[np.random.SeedSequence]:
    """One child SeedSequence per run, from the base seed."""
    return np.random.SeedSequence(base_seed).spawn(n)


def plan_runs(study: Study, *, limit: Optional[int] = None) -> List[RunSpec]:
    """Every run's id, seed and values, drawn in the driver from the base seed.

    Run ``i`` draws its random values from ``SeedSequence(seed).spawn(runs)[i]``
    in the order of the parameters; grid parameters cycle through their full
    factorial (the first grid parameter varies slowest), sequences through
    their values. Each run's ``simulation.seed`` is set to a 32-bit seed
    drawn from the same child (unless ``simulation.seed`` is swept).
    """
    n = study.n_runs if limit is None else min(limit, study.n_runs)
    children = run_seeds(study.base_seed, study.n_runs)[:n]
    grids = [(p, s) for p, s in study.parameters if isinstance(s, Grid)]
    combos = list(itertools.product(*[s.values for _, s in grids])) if grids else [()]
    bases = {p: base_value(study.scenario, p) for p, s in study.parameters if isinstance(s, Perturb)}
    out: List[RunSpec] = []
    for i, child in enumerate(children):
        seed = int(child.generate_state(1, dtype=np.uint32)[0])
        rng = np.random.Generator(np.random.PCG64(child))
        combo = dict(zip([p for p, _ in grids], combos[i % len(combos)]))
        values: Dict[str, Any] = {}
        for path, s in study.parameters:
            if isinstance(s, Constant):
                values[path] = _plain(s.value)
            elif isinstance(s, Sequence):
                values[path] = _plain(s.values[i % len(s.values)])
            elif isinstance(s, Grid):
                values[path] = _plain(combo[path])
            else:
                values[path] = _draw(s, rng, bases.get(path))
        if "simulation.seed" not in values:
            values["simulation.seed"] = seed
        out.append(RunSpec(run=i, seed=seed, overrides=values))
    return out


def flatten_value(path: str, value: Any) -> Dict[str, Any]:
    """Columns of one parameter value: ``path`` for a scalar, ``path[k]`` for list elements."""
    if isinstance(value, (list, tuple)):
        out: Dict[str, Any] = {}
        for k, v in enumerate(value):
            out.update(flatten_value(f"{path}[{k}]", v))
        return out
    return {path: value}


def parameter_columns(study: Study) -> List[str]:
    """The parameter columns of ``runs.parquet`` (from the first run's values)."""
    runs = plan_runs(study, limit=1)
    cols: List[str] = []
    for path, value in (runs[0].overrides.items() if runs else ()):
        if path == "simulation.seed":
            continue
        cols.extend(flatten_value(path, value))
    return cols


# --------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------


def _bundled_dir():
    from importlib import resources

    return resources.files("teamstack.sweep").joinpath("bundled")


def bundled_studies() -> List[str]:
    """Names of the bundled studies (``teamstack sweep NAME``)."""
    try:
        return sorted(p.name[:-5] for p in _bundled_dir().iterdir() if p.name.endswith(".yaml"))
    except (FileNotFoundError, NotADirectoryError):  # pragma: no cover
        return []


def load_study(path_or_name: Union[str, os.PathLike]) -> Study:
    """A study from a scenario file with a ``sweep:`` block, a study file
    (``scenario:`` + ``sweep:``) or the name of a bundled study.

    Raises :class:`~teamstack.errors.ScenarioError` (file, line, key) on any problem.
    """
    from ..scenario import load_scenario, parse_scenario

    text_name = os.fspath(path_or_name)
    path = Path(text_name)
    if not path.exists() and "/" not in text_name and path.suffix not in (".yaml", ".yml"):
        names = bundled_studies()
        if text_name not in names:
            raise ScenarioError(f"no such file, and no bundled study of that name{_suggest(text_name, names)} "
                                f"(bundled studies: {', '.join(names) or 'none'})", path=text_name)
        resource = _bundled_dir().joinpath(f"{text_name}.yaml")
        text, source, base_dir = resource.read_text(encoding="utf-8"), str(resource), None
    else:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ScenarioError("no such file", path=path) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"cannot read the file: {exc}", path=path) from None
        source, base_dir = str(path), path.parent
    try:
        doc = yaml.load(text, Loader=_yaml_loader())
    except yaml.YAMLError:
        doc = None  # the scenario loader reports the syntax error with its line
    if isinstance(doc, dict) and "scenario" in doc and "robots" not in doc:
        extra = [k for k in doc if k not in ("scenario", "sweep", "name", "description", "notes")]
        if extra:
            keys = ("scenario", "sweep", "name", "description", "notes")
            raise ScenarioError(f"unknown key {extra[0]!r} in a study file{_suggest(str(extra[0]), keys)} "
                                f"(keys: {', '.join(keys)})", path=source, line=_line_of(text, (extra[0],)),
                                key=str(extra[0]))
        ref = doc["scenario"]
        if not isinstance(ref, str):
            raise ScenarioError(f"expected a scenario file path or a bundled scenario name, got {ref!r}",
                                path=source, line=_line_of(text, ("scenario",)), key="scenario")
        target = ref
        if base_dir is not None and (ref.endswith((".yaml", ".yml")) or "/" in ref):
            target = str(base_dir / ref)
        scenario = load_scenario(target)
        if "sweep" not in doc:
            raise ScenarioError("missing key 'sweep'", path=source, line=1, key="sweep")
        return parse_sweep(doc["sweep"], scenario, text=text, source=source,
                           name=doc.get("name") or path.stem)
    scenario = parse_scenario(text, source=source, name=path.stem)
    if not isinstance(doc, dict) or "sweep" not in doc:
        raise ScenarioError("no 'sweep:' block: a sweep needs one (see docs/sweeps.md)", path=source, line=1,
                            key="sweep")
    return parse_sweep(doc["sweep"], scenario, text=text, source=source)
