"""Exception hierarchy of teamstack.

Every error raised on bad input is a subclass of :class:`TeamstackError`;
every exception and warning class of the package is defined here
(docs/design.md#errors). Errors raised by the C++ core are translated to these
classes by the extension module, so ``except teamstack.TeamstackError``
catches both.
"""

from __future__ import annotations

from typing import Any, Optional

__all__ = [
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


class TeamstackError(Exception):
    """Root of every error raised by teamstack."""


class InvalidArgumentError(TeamstackError, ValueError):
    """An argument has a wrong value or is out of its valid range."""


class ShapeError(InvalidArgumentError):
    """An array argument has the wrong shape."""


class RobotIndexError(TeamstackError, IndexError):
    """A robot index (or name) does not exist in the team."""


class UnknownTaskError(TeamstackError, LookupError):
    """A stack edit names a task that is not in the stack."""


class TransitionLimitError(TeamstackError):
    """More tasks would be in transition at once than the configured cap."""


class NumericalError(TeamstackError):
    """A computation produced a non-finite value."""


class ResultNotFoundError(TeamstackError, FileNotFoundError):
    """A result directory, or one of its files, does not exist."""


def _located(message: str, path: Any, line: Any, key: Any) -> str:
    """``path:line: key: message`` (the parts that are known)."""
    where = ""
    if path is not None:
        where = str(path) + (f":{line}" if line is not None else "") + ": "
    if key:
        where += f"{key}: "
    return where + message


class ScenarioWarning(UserWarning):
    """A scenario is valid but a setting is likely to misbehave.

    Carries the location of the key as :class:`ScenarioError` does
    (``path``, ``line``, ``key``, ``message``); its text is
    ``path:line: key: message``. The command-line tool prints it as
    ``path:line: warning: key: message``.
    """

    def __init__(self, message: str = "", *, path: Any = None, line: Optional[int] = None,
                 key: Optional[str] = None) -> None:
        self.path = None if path is None else str(path)
        self.line = line
        self.key = key or None
        super().__init__(_located(message, self.path, line, self.key))
        self.message = message


class ScenarioError(TeamstackError):
    """A scenario file is invalid.

    Attributes
    ----------
    path : str or None
        The file the problem was found in.
    line : int or None
        1-based line number of the offending key, when known.
    key : str or None
        Dotted path of the offending key, e.g. ``tasks[2].gain.tf``.
    """

    def __init__(self, message: str, *, path: object = None, line: Optional[int] = None,
                 key: Optional[str] = None) -> None:
        self.path = None if path is None else str(path)
        self.line = line
        self.key = key
        super().__init__(_located(message, self.path, line, key))
        self.message = message


class SweepError(TeamstackError):
    """A parameter sweep cannot start or could not finish (the message says how to resume)."""


class OutputPathError(TeamstackError):
    """An output path is not teamstack's to write: a directory holding files
    teamstack did not write (without ``force``), or a user's file in the way.
    Nothing is written or deleted when it is raised."""


class CalibrationError(TeamstackError):
    """A camera calibration cannot be computed, or a calibration file is not valid."""


class RobotLinkError(TeamstackError):
    """A robot link failed: its port cannot be opened or stopped accepting commands."""


class LabError(TeamstackError):
    """The live loop cannot start or run (bad configuration, robots never seen)."""


class ExportError(TeamstackError):
    """A result cannot be exported (bad format, output path exists, missing library)."""
