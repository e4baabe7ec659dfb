"""Task functions (paper Sec. II-B, docs/design.md#tasks).

Every task has a dimension ``dim`` (m), acts on some robots (``robots``; ``None``
means every robot of the team), and gives at a configuration ``q`` — shape
``(N, 2)`` or ``(2N,)``, positions in metres — and a time ``t`` in seconds:

- ``value(q, t)``: the error e, shape ``(m,)``;
- ``jacobian(q, t)``: de/dq, shape ``(m, 2N)``, analytic, zero outside the
  columns of the task's robots;
- ``time_derivative(q, t)``: de/dt of moving references, shape ``(m,)``.

Local tasks: :class:`Circle` (eq. 10), :class:`Obstacle` (eq. 11),
:class:`PairAvoidance`, :class:`Goal` (eq. 12). Global tasks (over all robots
or a subset): :class:`Mean` (eqs. 13-14), :class:`Variance` (eqs. 15-16),
:class:`AdjacentDistance` (eqs. 17-18). Points (circle centre, obstacle,
targets) are ``(x, y)`` or a moving :class:`teamstack.Path`. User tasks:
:class:`Custom`.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from .errors import InvalidArgumentError, ShapeError

from ._core import (
    AdjacentDistance,
    CallbackTask,
    Circle,
    Goal,
    Mean,
    Obstacle,
    PairAvoidance,
    PairAvoidanceSet,
    Path,
    Task,
    Variance,
    regular_polygon_adjacent_distance,
    regular_polygon_variance,
)

__all__ = [
    "Task",
    "Circle",
    "Obstacle",
    "PairAvoidance",
    "PairAvoidanceSet",
    "Goal",
    "Mean",
    "Variance",
    "AdjacentDistance",
    "Custom",
    "Path",
    "regular_polygon_variance",
    "regular_polygon_adjacent_distance",
]


class Custom(CallbackTask):
    """A task defined by your own Python code, usable anywhere a built-in task is.

    Parameters
    ----------
    dim : int
        Task dimension m.
    value : callable ``value(q, t) -> (m,)``
        The error e(q, t); ``q`` is passed with shape ``(N, 2)`` [m], ``t`` in s.
    jacobian : callable ``jacobian(q, t) -> (m, 2N)``
        The full Jacobian de/dq (columns ordered x_0, y_0, x_1, y_1, ...).
    time_derivative : callable ``time_derivative(q, t) -> (m,)``, optional
        de/dt for time-varying references (default: zero).
    robots : sequence of int, optional
        The robots the task involves (default: all). Only their Jacobian
        columns are used; declaring them lets the solver exploit sparsity.
    name : str
        Name shown in diagnostics.

    Notes
    -----
    The callables run inside :meth:`Controller.step`. They must not edit
    the controller that is stepping: ``insert``, ``remove``, ``swap``,
    ``add_task``, ``add_level``, ``set_damping``, ``reset`` and ``step``
    called from them are refused with
    :class:`~teamstack.errors.InvalidArgumentError` (the step fails with
    it and the stack is left as it was). Decide in the callback, edit after
    ``step()`` has returned.

    Example
    -------
    >>> import numpy as np, teamstack as ts
    >>> # keep robot 0's x coordinate at 1 m
    >>> t = ts.tasks.Custom(1, value=lambda q, t: [q[0, 0] - 1.0],
    ...                     jacobian=lambda q, t: np.eye(1, 2 * len(q)))
    """

    def __init__(
        self,
        dim: int,
        value: Callable,
        jacobian: Callable,
        time_derivative: Optional[Callable] = None,
        robots: Optional[Sequence[int]] = None,
        name: str = "",
    ):
        label = name or "custom"

        def wrap(fn, what, ndim):
            if fn is None and what == "time_derivative":
                return None
            if not callable(fn):
                raise InvalidArgumentError(
                    f"{what}: expected a callable {what}(q, t), got {type(fn).__name__}"
                )

            def call(q, t):
                raw = fn(np.asarray(q).reshape(-1, 2), t)
                try:
                    out = np.asarray(raw, dtype=float)
                except (TypeError, ValueError) as exc:
                    raise ShapeError(
                        f"task '{label}': {what}(q, t) returned {type(raw).__name__}, "
                        f"expected an array of numbers"
                    ) from exc
                if ndim == 1 and out.ndim > 1:
                    raise ShapeError(f"task '{label}': {what}(q, t) returned shape {out.shape}, expected ({dim},)")
                if ndim == 2 and out.ndim != 2:
                    raise ShapeError(
                        f"task '{label}': {what}(q, t) returned shape {out.shape}, expected ({dim}, 2N)"
                    )
                return out.reshape(-1) if ndim == 1 else out

            return call

        super().__init__(
            int(dim),
            wrap(value, "value", 1),
            wrap(jacobian, "jacobian", 2),
            wrap(time_derivative, "time_derivative", 1),
            None if robots is None else [int(r) for r in robots],
            name,
            "custom",
        )
