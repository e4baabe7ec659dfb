"""The examples run and do what they say."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def found(pattern: str, text: str) -> str:
    """The first group of the first match of ``pattern`` in ``text`` (which must match)."""
    m = re.search(pattern, text)
    assert m is not None, (pattern, text)
    return m.group(1)


def test_online_loop_example():
    out = subprocess.run([sys.executable, str(EXAMPLES / "online_loop.py")], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    radii = [float(x) for x in found(r"radii \[([^\]]*)\]", out).split()]
    assert len(radii) == 3 and all(abs(r - 0.8) < 0.02 for r in radii)
    goal = float(found(r"goal2 error ([0-9.e-]+) m", out))
    change = float(found(r"velocity change ([0-9.e-]+) m/s", out))
    assert goal < 0.01  # reached at its prescribed time (1 % of the 0.5 m it had to travel, and noise)
    assert change < 0.02  # no jump when the goal is inserted
