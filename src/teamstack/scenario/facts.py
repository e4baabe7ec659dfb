"""Numbers the scenario format takes from the C++ core, read in one place.

Defaults and limits that the core defines (the default TBG δ, the transition
cap and its largest allowed value, robot presets, the default look-ahead) are
read here from :mod:`teamstack._core`, so the scenario schema, its messages and
the JSON Schema never restate them. When the core exports a named constant
(``_core.DEFAULT_DELTA`` and the like) it is used; otherwise the value is
read from the core's own objects (a default-constructed ``TBG``,
``Controller``, ``RobotParams``). To follow a change of the core, nothing
in the scenario package needs editing.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Optional

from .. import _core

__all__ = ["DEFAULT_DELTA", "DEFAULT_ALPHA", "DEFAULT_ALPHA0", "DEFAULT_DT", "DEFAULT_LOOKAHEAD",
           "DEFAULT_TRANSITION_CAP", "MAX_TRANSITION_CAP", "EARLY_MARGIN", "TBG_PEAK", "PRESET_NAMES",
           "preset", "MAX_STEPS", "MAX_NAME_LENGTH", "MAX_MAGNITUDE"]


def _named(name: str, fallback: Any) -> Any:
    value = getattr(_core, name, None)
    return fallback if value is None else value


def _max_cap() -> int:
    """Largest transition cap the core's Controller accepts (asked, not assumed)."""
    named = getattr(_core, "MAX_TRANSITION_CAP", None)
    if named is not None:
        return int(named)
    ok = 1
    for cap in range(2, 65):
        try:
            _core.Controller(1, transition_cap=cap)
        except Exception:  # the core refuses it: the previous one is the largest
            break
        ok = cap
    return ok


DEFAULT_DELTA: float = float(_named("DEFAULT_DELTA", _core.TBG(0.0, 1.0).delta))
"""Default δ of a TBG gain (the core's ``TBG`` default)."""
DEFAULT_ALPHA0: float = float(_named("DEFAULT_ALPHA0", _core.TBG(0.0, 1.0).alpha0))
"""Default α0 of a TBG gain [1/s]."""
DEFAULT_ALPHA: float = float(_named("DEFAULT_ALPHA", 1.0))
"""Default α of a constant gain [1/s]."""
DEFAULT_DT: float = float(_named("DEFAULT_DT", 0.001))
"""Default integration step [s]."""
DEFAULT_LOOKAHEAD: float = float(_named("DEFAULT_LOOKAHEAD", _core.RobotParams("unicycle").lookahead))
"""Default look-ahead b of a unicycle [m] (the core's ``RobotParams`` default)."""
DEFAULT_TRANSITION_CAP: int = int(_named("DEFAULT_TRANSITION_CAP", _core.Controller(1).transition_cap))
"""Default cap on simultaneous transitions (the core's ``Controller`` default)."""
MAX_TRANSITION_CAP: int = _max_cap()
"""Largest transition cap the core accepts (each step runs up to 2^cap solves)."""
EARLY_MARGIN: float = float(_named("EARLY_MARGIN", 0.2))
"""Default ``activation_distance - safety_distance`` of the early policy [m]
(the core's default for a NaN activation distance, docs/design.md#switching)."""
TBG_PEAK: float = float(_named("TBG_PEAK_CONSTANT", 3.42))
"""Peak of the TBG gain: α_max ≈ TBG_PEAK / (T δ^(1/3)) (docs/design.md#gains)."""
PRESET_NAMES: tuple[str, ...] = tuple(_named("ROBOT_PRESETS", {"create1": 0, "create2": 0}))
"""Robot presets the core defines (``RobotParams.preset``)."""

MAX_STEPS: int = 2**31 - 1
"""Most control ticks and integration steps of a run (the core counts them in ``int``)."""
MAX_NAME_LENGTH: int = 200
"""Longest task, robot, obstacle or scenario name [characters]."""
MAX_MAGNITUDE: float = 1e12
"""Largest magnitude of any number in a scenario: squares and sums of squares of
such numbers stay far from overflow in the core."""


@lru_cache(maxsize=None)
def preset(name: str) -> dict[str, Optional[float]]:
    """Wheel geometry, speed limit and body radius of a preset [m, m, m/s, m], from the core."""
    named = getattr(_core, "ROBOT_PRESETS", None)
    if named is not None:
        d: dict[str, Optional[float]] = {k: float(v) if v is not None else None for k, v in dict(named[name]).items()}
        speed = d.get("max_wheel_speed")
        if speed is not None and not math.isfinite(speed):
            d["max_wheel_speed"] = None
        return d
    p = _core.RobotParams.preset(name)
    speed = p.max_wheel_speed
    return {"axle_length": float(p.axle_length), "wheel_diameter": float(p.wheel_diameter),
            "max_wheel_speed": float(speed) if speed is not None and math.isfinite(speed) else None}
