"""Scenario files: line-aware YAML, validation, variants and the bundled scenarios.

The public names are those of :mod:`teamstack.scenario.loader`; it (and with it
the pydantic models of the format, :mod:`teamstack.scenario.models`) is imported
on first use of one of them, so that the format's building blocks (``schema``,
``yamltree``, ``registry``) can be imported on their own, as
:mod:`teamstack.sweep.spec` does for the ``sweep:`` block that the models
include.
"""

import importlib
import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .loader import *  # noqa: F401,F403
    from .loader import __all__  # noqa: F401


_SUBMODULES = frozenset(f[:-3] for f in os.listdir(os.path.dirname(__file__)) if f.endswith(".py"))


def __getattr__(name: str) -> Any:
    if name.startswith("__") and name != "__all__":  # probes (__wrapped__, __test__, ...) load nothing
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if name in _SUBMODULES:  # teamstack.scenario.models and the like, as attributes
        return importlib.import_module(f"{__name__}.{name}")
    loader = importlib.import_module(f"{__name__}.loader")
    if name == "__all__":
        return loader.__all__
    if name in loader.__all__:
        value = getattr(loader, name)
        globals()[name] = value  # once: later lookups do not come here
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
