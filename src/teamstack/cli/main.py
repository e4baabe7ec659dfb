"""The ``teamstack`` command-line tool.

    teamstack run SCENARIO [--out DIR] [--variant NAME ...] [--csv] [--no-plot] [--formats png,pdf] [--quiet] [--force]
    teamstack plot DIR [--formats png,pdf] [--out OUTDIR] [--force]
    teamstack animate DIR [--out FILE] [--fps N] [--max-frames N]
    teamstack validate FILE
    teamstack examples
    teamstack sweep STUDY --out DIR [--scheduler ADDRESS | --workers N | --serial]
    teamstack sweep-report DIR
    teamstack calibrate SOURCE... --markers FILE [--out FILE]       (see docs/lab.md)
    teamstack live SCENARIO --calibration FILE --camera 0 --robot R1=PORT ... [--dry-run]
    teamstack export RESULT --format mcap|rosbag2 [--out PATH]

Exit codes: 0 success, 1 the package is not usable (e.g. its compiled core is
missing), 2 bad input (invalid scenario, missing directory or file, bad
option, an output directory that holds files teamstack did not write),
130 interrupted (Ctrl-C; nothing is left half-written).

Output is written through :mod:`teamstack.results.output`: a non-empty
directory teamstack did not write is refused unless ``--force``, and no file
of the user's is ever replaced or deleted (docs/reliability.md).

A scenario with ``variants`` runs the base scenario and every variant (or the
ones named with ``--variant``): the base result goes to DIR, each variant's
to DIR/<variant>/, and the comparison figures (``compare_*``) to DIR, all
written at once when every run has finished.
The heavy modules (the compiled core, matplotlib) are imported inside the
commands that need them.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, List, NoReturn, Optional, Sequence

from ..errors import TeamstackError

if TYPE_CHECKING:  # the package is imported lazily (_import_core), to report a missing core
    from ..scenario import Scenario

__all__ = ["main", "build_parser", "format_summary", "warning_text"]

PROG = "teamstack"
EXIT_OK = 0
EXIT_UNUSABLE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class _ArgumentParser(argparse.ArgumentParser):
    """argparse whose errors use the tool's format (``teamstack: error: ...``)."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{PROG}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog=PROG,
        description="Hierarchical task-based control of robot teams: run scenarios, plot and animate results.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_ArgumentParser)

    p = sub.add_parser("run", help="simulate a scenario and save the result (and its figures)")
    p.add_argument("scenario", metavar="SCENARIO", help="bundled scenario name or path to a YAML file")
    p.add_argument("--out", metavar="DIR", help="result directory (default: results/<scenario name>)")
    p.add_argument("--variant", nargs="+", action="extend", metavar="NAME",
                   help="run only these variants of the scenario (the base always runs; default: all)")
    p.add_argument("--csv", action="store_true",
                   help="also write trajectory.csv: positions, velocities, wheel speeds, task errors "
                        "(signed for distance tasks), activations and gains, units in the header")
    p.add_argument("--no-plot", action="store_true", help="do not write the figures")
    _add_formats(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.add_argument("--force", action="store_true",
                   help="also write into a non-empty directory teamstack did not write (next to its files, "
                        "which are never replaced or deleted)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("plot", help="write the figures of a saved result (and the comparison of its variants)")
    p.add_argument("directory", metavar="DIR", help="result directory written by 'teamstack run'")
    _add_formats(p)
    p.add_argument("--out", metavar="OUTDIR", help="where to write the figures (default: DIR)")
    p.add_argument("--linear", action="store_true", help="linear (not logarithmic) error axis")
    p.add_argument("--force", action="store_true",
                   help="also write into a non-empty OUTDIR teamstack did not write (its files are never replaced)")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("animate", help="write an animation of a saved result: GIF, or MP4 with the video extra "
                                       "(pip install 'teamstack[video]')")
    p.add_argument("directory", metavar="DIR", help="result directory written by 'teamstack run'")
    p.add_argument("--out", metavar="FILE", help="output .gif or .mp4 (default: DIR/animation.gif)")
    p.add_argument("--fps", type=float, default=20.0, metavar="N", help="frames per second (default: 20)")
    p.add_argument("--max-frames", type=int, default=300, metavar="N",
                   help="at most this many frames; longer runs play faster (default: 300)")
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser("validate", help="check a scenario file without running it")
    p.add_argument("file", metavar="FILE", help="scenario YAML file or bundled scenario name")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("examples", help="list the bundled scenarios")
    p.set_defaults(func=_cmd_examples)

    p = sub.add_parser("schema", help="write the JSON Schema of scenario files (for editors and validators)")
    p.add_argument("--out", metavar="FILE", help="write it to FILE (default: standard output)")
    p.set_defaults(func=_cmd_schema)

    from ..sweep.cli import add_commands as _add_sweep_commands  # sweep, sweep-report (docs/sweeps.md)
    _add_sweep_commands(sub)
    from ..lab.cli import add_commands as _add_lab_commands  # calibrate, live, export

    _add_lab_commands(sub)
    return parser


def _formats_list(text: str) -> List[str]:
    formats = [f.strip() for f in text.split(",") if f.strip()]
    if not formats:
        raise argparse.ArgumentTypeError(f"expected formats separated by commas, e.g. png,pdf; got {text!r}")
    return formats


def _add_formats(p: argparse.ArgumentParser) -> None:
    p.add_argument("--formats", "--format", dest="format", nargs="+", type=_formats_list, default=None,
                   metavar="FMT", help="figure formats, e.g. --formats png,pdf (default: png)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="processes drawing the figures (default: one per idle CPU)")


def _formats(args: argparse.Namespace) -> List[str]:
    from ..viz.plots import DEFAULT_FORMATS

    if not args.format:
        return list(DEFAULT_FORMATS)
    return [f for group in args.format for f in group]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with _warnings_as_diagnostics():
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except TeamstackError as exc:
        _error(str(exc))
        return EXIT_BAD_INPUT
    except OSError as exc:
        _error(_os_message(exc))
        return EXIT_BAD_INPUT
    except _Unusable as exc:
        _error(str(exc))
        return EXIT_UNUSABLE


class _Unusable(Exception):
    """The package itself cannot work here (e.g. the compiled core is missing)."""


def _error(message: str) -> None:
    print(f"{PROG}: error: {message}", file=sys.stderr)


def warning_text(message: Warning | str, category: type = UserWarning) -> str:
    """How the tool prints a warning: a scenario warning as
    ``file:line: warning: key: message`` (the location of the scenario key, as
    errors name it), any other as ``teamstack: warning: message``."""
    from ..errors import ScenarioWarning

    if isinstance(message, ScenarioWarning) and message.path is not None:
        where = message.path + (f":{message.line}" if message.line is not None else "")
        return f"{where}: warning: " + (f"{message.key}: " if message.key else "") + message.message
    text = str(message)
    if category is not UserWarning and not issubclass(category, ScenarioWarning):
        text = f"{category.__name__}: {text}"  # e.g. a RuntimeWarning of numpy
    return f"{PROG}: warning: {text}"


@contextlib.contextmanager
def _warnings_as_diagnostics():
    """Print the warnings raised while a command runs in the tool's format
    (:func:`warning_text`), not Python's (which names the source line of
    teamstack that emitted it)."""
    def show(message: Any, category: Any, filename: str, lineno: int, file: Any = None,
             line: Optional[str] = None) -> None:
        print(warning_text(message, category), file=sys.stderr if file is None else file)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def _os_message(exc: OSError) -> str:
    if exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


def _import_core():
    """The top-level package with the compiled core (lazily)."""
    try:
        import teamstack
        from teamstack import scenario as _scenario  # noqa: F401
    except ImportError as exc:
        raise _Unusable(f"cannot import the teamstack core ({exc}); is the package built and installed "
                        "(pip install .)?") from None
    return teamstack


# ----------------------------------------------------------------------------
# run
# ----------------------------------------------------------------------------


def _scenario_name(scenario: Scenario, given: str) -> str:
    name = scenario.name
    if not name:
        name = Path(given).stem if given.lower().endswith((".yaml", ".yml")) else given
    name = str(name).replace(os.sep, "_")
    if os.altsep:
        name = name.replace(os.altsep, "_")
    return name or "scenario"


def _progress_bar(desc: str) -> tuple[Callable[[float], None], Callable[[], None]]:
    """A tqdm bar on stderr that appears only if the run lasts more than ~1 s.

    Returns ``(callback, close)``; the callback takes the fraction done."""
    from tqdm import tqdm

    total = 1000
    bar = tqdm(total=total, delay=1.0, file=sys.stderr, desc=desc, leave=False, dynamic_ncols=True,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")

    def progress(fraction_done: float) -> None:
        try:
            f = float(fraction_done)
        except (TypeError, ValueError):
            return
        n = int(round(min(max(f, 0.0), 1.0) * total))
        if n > bar.n:
            bar.update(n - bar.n)

    return progress, bar.close


@contextlib.contextmanager
def _figures_bar(args: argparse.Namespace, name: str, total: int) -> Iterator[Callable[[], None]]:
    """Progress over `total` figure sets (drawing dominates a run's wall time); yields
    a callable to call after each set. Shown only after ~1 s, never with --quiet."""
    if args.quiet or total == 0:
        yield lambda: None
        return
    progress, close = _progress_bar(f"{name}: figures")
    done = [0]

    def advance() -> None:
        done[0] += 1
        progress(done[0] / total)

    try:
        yield advance
    finally:
        close()


def _cmd_run(args: argparse.Namespace) -> int:
    teamstack = _import_core()
    from ..viz.plots import plot_result
    from ..results.output import check_output_dir, output_directory

    load_scenario, simulate = teamstack.load_scenario, teamstack.simulate
    scenario = load_scenario(args.scenario)
    name = _scenario_name(scenario, args.scenario)
    out = Path(args.out) if args.out else Path("results") / name
    check_output_dir(out, force=args.force)  # refused before simulating, not after
    if scenario.variants or args.variant:
        return _run_variants(args, scenario, name, out, simulate)

    progress: Optional[Callable[[float], None]] = None
    close: Callable[[], None] = lambda: None  # noqa: E731
    if not args.quiet:
        progress, close = _progress_bar(name)
    start = time.perf_counter()
    try:
        result = simulate(scenario, progress=progress)
    finally:
        close()
    wall = time.perf_counter() - start

    # Result files and figures appear together or not at all.
    with output_directory(out, replace=True, force=args.force) as tmp:
        result.write_files(tmp, csv=args.csv)
        if not args.no_plot:
            with _figures_bar(args, name, 1) as advance:
                plot_result(result, tmp, formats=_formats(args), jobs=args.jobs)
                advance()
    if not args.quiet:
        print(format_summary(result.summary, name=name, wall_time=wall))
        print(f"wrote {out}")
    return EXIT_OK


def _run_variants(args: argparse.Namespace, scenario: Scenario, name: str, out: Path,
                  simulate: Callable[..., Any]) -> int:
    """``run`` of a scenario with variants: base in ``out``, variants in subdirectories."""
    from ..sim.variants import BASE_RUN, run_line, select_runs
    from ..viz.plots import plot_comparison, plot_result
    from ..results.output import output_directory

    if args.variant and not scenario.variants:
        raise TeamstackError(f"scenario {name!r} has no variants (--variant {' '.join(args.variant)})")
    runs = select_runs(scenario, args.variant)
    results: dict = {}
    walls: dict = {}
    for key, sc in runs:
        progress: Optional[Callable[[float], None]] = None
        close: Callable[[], None] = lambda: None  # noqa: E731
        if not args.quiet:
            progress, close = _progress_bar(f"{name} [{key}]")
        start = time.perf_counter()
        try:
            results[key] = simulate(sc, progress=progress)
        finally:
            close()
        walls[key] = time.perf_counter() - start

    # Every run, its figures and the comparison appear together or not at all.
    n_figure_sets = 0 if args.no_plot else len(results) + (len(results) > 1)
    with output_directory(out, replace=True, force=args.force) as tmp, \
            _figures_bar(args, name, n_figure_sets) as advance:
        for key, result in results.items():
            where = tmp if key == BASE_RUN else tmp / key
            where.mkdir(exist_ok=True)
            result.write_files(where, csv=args.csv)
            if not args.no_plot:
                plot_result(result, where, formats=_formats(args), jobs=args.jobs)
                advance()
        if not args.no_plot and len(results) > 1:
            plot_comparison(results, tmp, formats=_formats(args), jobs=args.jobs)
            advance()
    if not args.quiet:
        width = max(len(k) for k in results)
        print(f"{name}: {len(results)} runs ({', '.join(results)}), simulated in {sum(walls.values()):.3g} s")
        for key, result in results.items():
            print("  " + run_line(key, result.summary, width=width))
        print(f"wrote {out}" + (f" (variants in {out}{os.sep}<variant>)" if len(results) > 1 else ""))
    return EXIT_OK


def _fmt(x: Any, spec: str = ".3g", unit: str = "") -> str:
    if x is None:
        return "-"
    return f"{x:{spec}}{unit}"


def format_summary(summary: dict, *, name: str = "", wall_time: Optional[float] = None) -> str:
    """A short human-readable report of ``SimulationResult.summary``."""
    lines = []
    head = f"{name}: " if name else ""
    head += (f"{_plural(summary['n_robots'], 'robot')}, {_plural(summary['n_tasks'], 'task')} in "
             f"{_plural(summary['n_levels'], 'level')}; "
             f"{summary['simulated_time']:.2f} s simulated in {summary['n_control_steps']} control steps")
    if wall_time is not None:
        head += f", wall time {wall_time:.2f} s"
    lines.append(head)
    tasks = summary.get("tasks", {})
    if tasks:
        width = max(12, max(len(n) for n in tasks))
        lines.append(f"  {'task':<{width}}  lvl  {'tf [s]':>7}  {'|e(tf)|':>9}  {'residual':>9}  {'ratio':>6}"
                     f"  {'|e(end)|':>9}")
        for n, s in tasks.items():
            lines.append(
                f"  {n:<{width}}  {s['level']:>3}  {_fmt(s['tf'], '.2f'):>7}  {_fmt(s['error_at_tf'], '.3g'):>9}"
                f"  {_fmt(s['residual'], '.3g'):>9}  {_fmt(s['error_at_tf_over_residual'], '.2f'):>6}"
                f"  {_fmt(s['error_end'], '.3g'):>9}"
            )
    jump = summary["max_velocity_jump"]
    if jump["robot"] is not None:
        lines.append(f"max velocity jump: {jump['value']:.4g} m/s ({jump['robot']} at t = {jump['time']:.2f} s)")
    for n, o in summary.get("obstacles", {}).items():
        if o["min_distance"] is None:
            continue
        lines.append(f"obstacle {n}: min clearance {o['min_clearance']:+.3g} m (min distance "
                     f"{o['min_distance']:.3g} m, safety {o['safety_distance']:.3g} m; {o['robot']} at "
                     f"t = {o['time']:.2f} s)")
    pairs = [p for p in summary.get("robot_pairs", []) if p["min_distance"] is not None]
    if pairs:
        p = min(pairs, key=lambda e: e["min_distance"])
        lines.append(f"closest robots: {p['robots'][0]}-{p['robots'][1]} {p['min_distance']:.3g} m "
                     f"at t = {p['time']:.2f} s")
    timing = summary.get("step_wall_time_us", {})
    if timing.get("median") is not None:
        lines.append(f"control step: median {timing['median']:.3g} us, p99 {timing['p99']:.3g} us")
    return "\n".join(lines)


# ----------------------------------------------------------------------------
# plot, animate
# ----------------------------------------------------------------------------


def _existing_dir(path: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise TeamstackError(f"{p}: no such directory")
    if not p.is_dir():
        raise TeamstackError(f"{p}: not a directory")
    return p


def _cmd_plot(args: argparse.Namespace) -> int:
    directory = _existing_dir(args.directory)
    from ..sim.variants import BASE_RUN, find_runs
    from ..viz.plots import plot_comparison, plot_result

    runs = find_runs(directory)
    where = Path(args.out) if args.out else directory
    if len(runs) <= 1 and BASE_RUN in runs or not runs:
        # a single result (or none: plot_result explains what is missing)
        paths = plot_result(directory, out_dir=args.out, formats=_formats(args), log_errors=not args.linear,
                            force=args.force, jobs=args.jobs)
        print(f"wrote {len(paths)} figures to {where}")
        return EXIT_OK
    from ..results.store import load_result

    from ..results.output import check_output_dir

    check_output_dir(where, force=args.force)  # refused before drawing anything
    results = {key: load_result(run_dir) for key, run_dir in runs.items()}
    count = 0
    for key, run_dir in runs.items():
        target = run_dir if args.out is None else (where if run_dir == directory else where / run_dir.name)
        count += len(plot_result(results[key], out_dir=target, formats=_formats(args),
                                 log_errors=not args.linear, force=args.force, jobs=args.jobs))
    count += len(plot_comparison(results, where, formats=_formats(args), log_errors=not args.linear,
                                 force=args.force, jobs=args.jobs))
    print(f"wrote {count} figures for {len(runs)} runs ({', '.join(runs)}) and their comparison to {where}")
    return EXIT_OK


def _cmd_animate(args: argparse.Namespace) -> int:
    directory = _existing_dir(args.directory)
    from ..viz.animate import animate_result

    out = Path(args.out) if args.out else directory / "animation.gif"
    progress, close = _progress_bar(f"{out.name}: frames")
    try:
        animate_result(directory, out, fps=args.fps, max_frames=args.max_frames, progress=progress)
    finally:
        close()
    print(f"wrote {out}")
    return EXIT_OK


# ----------------------------------------------------------------------------
# validate, examples
# ----------------------------------------------------------------------------


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _cmd_validate(args: argparse.Namespace) -> int:
    path = Path(args.file)
    _import_core()
    from teamstack.scenario import load_scenario, validate_file

    # a file, or the name of a bundled scenario (as for `run`)
    info = validate_file(path) if path.is_file() else load_scenario(args.file)
    counts = (_plural(len(info.robots), "robot"), _plural(len(info.tasks), "task"), _plural(len(info.levels), "level"))
    print(f"{args.file}: ok ({', '.join(counts)})")
    return EXIT_OK


def _cmd_schema(args: argparse.Namespace) -> int:
    _import_core()
    import json

    from teamstack.results.output import output_file
    from teamstack.scenario import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    if not args.out:
        sys.stdout.write(text)
        return EXIT_OK
    with output_file(args.out) as tmp:  # the safe writer: never replaces a file of the user's
        tmp.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return EXIT_OK


def _cmd_examples(args: argparse.Namespace) -> int:
    _import_core()
    from teamstack import scenario as scenario_mod

    entries = [(name, " ".join(description.split())) for name, description in scenario_mod.list_scenarios()]
    if not entries:
        print("no bundled scenarios")
        return EXIT_OK
    width = max(len(n) for n, _ in entries)
    for n, d in entries:
        print(f"{n:<{width}}  {d}".rstrip())
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
