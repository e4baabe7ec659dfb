"""Ctrl-C stops a simulation within a fraction of a second, with or without a
progress bar, and leaves nothing half-written.

The C++ loop runs Python's signal handlers about every 0.1 s of wall time
(``PyErr_CheckSignals`` in the bindings' poll). Each test starts a long run
in a subprocess, sends SIGINT once the loop is running and measures how long
the process takes to stop; before the poll existed the loop ignored SIGINT
until it ended (many seconds later).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import teamstack  # noqa: E402

# the directory the teamstack under test is imported from (the checkout's src/ or site-packages)
SRC = Path(teamstack.__file__).resolve().parent.parent
MINIMAL = Path(__file__).parent / "data" / "scenarios" / "minimal.yaml"

# Generous: the poll runs every 0.1 s; process exit on a loaded CI machine adds to it (2.25 s
# measured to exit with a load average of 11 on 2 cores). Without the poll a run ignores SIGINT
# until it ends, minutes later here.
MAX_DELAY = 5.0


def long_scenario(tmp_path: Path, duration: float = 2000.0) -> Path:
    # a fine integration step makes the run long in wall time (about 2e7 steps) with a small log
    text = MINIMAL.read_text().replace("duration: 6.0", f"duration: {duration}").replace("dt: 0.001", "dt: 0.0001")
    assert f"duration: {duration}" in text and "dt: 0.0001" in text
    path = tmp_path / "long.yaml"
    path.write_text(text)
    return path


def env() -> dict:
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
                PYTHONUNBUFFERED="1")


def interrupt_after_ready(proc: subprocess.Popen, ready: str, settle: float = 0.7) -> float:
    """Wait for the line `ready` on stdout, let the loop run `settle` s, send SIGINT;
    return the seconds until the process exits."""
    assert proc.stdout is not None and proc.stderr is not None
    deadline = time.monotonic() + 120
    while True:
        line = proc.stdout.readline()
        assert line or proc.poll() is None, f"exited before {ready!r}: {proc.stderr.read()}"
        if line.strip() == ready:
            break
        assert time.monotonic() < deadline, f"no {ready!r}"
    time.sleep(settle)
    assert proc.poll() is None, "the run ended before it could be interrupted; make it longer"
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail("SIGINT ignored for 60 s")
    return time.monotonic() - sent


@pytest.mark.parametrize("with_progress", [False, True])
def test_simulate_from_python_stops_on_sigint(tmp_path, with_progress):
    scenario = long_scenario(tmp_path)
    code = textwrap.dedent(f"""
        import time, teamstack as ts
        sc = ts.load_scenario({str(scenario)!r})
        progress = (lambda f: None) if {with_progress} else None
        print("ready", flush=True)
        start = time.monotonic()
        try:
            ts.simulate(sc, progress=progress)
        except KeyboardInterrupt:
            print("interrupted after", time.monotonic() - start, flush=True)
            raise SystemExit(7)
        print("finished", flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env())
    delay = interrupt_after_ready(proc, "ready")
    assert proc.stdout is not None and proc.stderr is not None
    out = proc.stdout.read()
    assert proc.returncode == 7, (proc.returncode, out, proc.stderr.read())
    assert "interrupted after" in out
    assert delay < MAX_DELAY, f"stopped {delay:.2f} s after SIGINT"


def test_cli_run_quiet_stops_on_sigint_and_writes_nothing(tmp_path):
    scenario = long_scenario(tmp_path)
    out = tmp_path / "out"
    # `ready` is printed by a wrapper right before the CLI starts simulating (after its imports)
    code = textwrap.dedent(f"""
        import sys
        import teamstack, teamstack.viz.plots
        from teamstack import cli
        real = teamstack.simulate
        def simulate(*a, **k):
            print("ready", flush=True)
            return real(*a, **k)
        teamstack.simulate = simulate
        sys.exit(cli.main(["run", {str(scenario)!r}, "--out", {str(out)!r}, "--quiet"]))
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env())
    delay = interrupt_after_ready(proc, "ready")
    assert proc.stderr is not None
    err = proc.stderr.read()
    assert proc.returncode == 130, (proc.returncode, err)
    assert "interrupted" in err and "Traceback" not in err
    assert delay < MAX_DELAY, f"stopped {delay:.2f} s after SIGINT"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.yaml"]  # no result, no staging directory


def test_progress_callback_return_values():
    """Any truthy value continues, a falsy one stops; a value without a truth value is its own error."""
    import numpy as np

    import teamstack as ts

    sc = ts.load_scenario(MINIMAL)
    full = ts.simulate(sc).n_samples
    for keep_going in (True, np.bool_(True), 1, np.int64(2), "yes", [1], None):
        assert ts.simulate(sc, progress=lambda f, v=keep_going: v).n_samples == full, keep_going  # type: ignore[misc]
    stop: object
    for stop in (False, np.bool_(False), 0, np.int64(0), "", []):
        assert ts.simulate(sc, progress=lambda f, v=stop: v).n_samples < full, stop  # type: ignore[misc]
    with pytest.raises(ValueError, match="truth value"):
        ts.simulate(sc, progress=lambda f: np.array([True, False]))
