"""The ``sweep`` and ``sweep-report`` subcommands of the ``teamstack`` tool.

    teamstack sweep STUDY --out DIR [--scheduler tcp://host:8786 | --workers N | --serial]
                    [--batch-size N] [--save-trajectories] [--dashboard] [--quiet]
    teamstack sweep-report DIR [--no-figures]

Both are registered by :func:`add_commands`; errors are ``TeamstackError``\\ s
(exit code 2), Ctrl-C exits with 130 and the finished runs stay saved.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["add_commands"]


def add_commands(sub: Any) -> None:  # the subparsers action of the CLI
    """Add ``sweep`` and ``sweep-report`` to the tool's subparsers."""
    p = sub.add_parser("sweep", help="run a parameter sweep / Monte Carlo study on Dask (resumable)")
    p.add_argument("study", metavar="STUDY",
                   help="scenario file with a 'sweep:' block, a study file, or a bundled study (exp1_montecarlo)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="sweep directory: new, empty, or this study's own (a rerun resumes)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of a running Dask scheduler (tcp://host:8786); default: a local cluster")
    where.add_argument("--workers", type=int, metavar="N",
                       help="workers of the local cluster (default: one per core)")
    where.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    p.add_argument("--batch-size", type=int, metavar="N", help="runs per Dask task (default: automatic, <= 50)")
    p.add_argument("--save-trajectories", action="store_true",
                   help="also save every run's result under DIR/trajectories/")
    p.add_argument("--dashboard", action="store_true", help="start the Dask dashboard of the local cluster")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("sweep-report", help="table and figures (PNG) of a finished sweep")
    p.add_argument("directory", metavar="DIR", help="sweep directory written by 'teamstack sweep'")
    p.add_argument("--no-figures", action="store_true", help="only print the table")
    p.set_defaults(func=_cmd_report)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from . import sweep

    try:
        outcome = sweep(args.study, args.out, scheduler=args.scheduler, workers=args.workers, serial=args.serial,
                        batch_size=args.batch_size, save_trajectories=args.save_trajectories,
                        dashboard=args.dashboard, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"teamstack: interrupted; the finished runs are saved in {args.out}; rerun the same command "
              "to run the rest", file=sys.stderr)
        raise
    rate = outcome.new / outcome.wall_time if outcome.wall_time > 0 else float("nan")
    print(f"{outcome.directory}: {outcome.done}/{outcome.total} runs ({outcome.failed} failed); "
          f"{outcome.new} run now in {outcome.wall_time:.1f} s ({rate:.1f} runs/s)")
    if outcome.failed:
        from .run import read_runs

        errors = [e for e in read_runs(outcome.directory).column("error").to_pylist() if e]
        print(f"first failure: {errors[0]}", file=sys.stderr)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .reporting import report

    text, paths = report(args.directory, figures=not args.no_figures)
    print(text)
    for p in paths:
        print(f"wrote {p}")
    return 0
