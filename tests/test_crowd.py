"""The bundled antipodal crowd (scripts/make_crowd.py): N Create 2 robots swap across
a circle with barrier pair avoidance under wheel and acceleration limits. N = 8 and 16
here; 32 and 64 in bench/bench_crowd.py (longer)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import teamstack as ts

ROOT = Path(__file__).resolve().parents[1]


def test_bundled_crowds_are_generated():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_crowd.py"), "--check"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    names = [n for n, _ in ts.list_scenarios()]
    assert {"crowd8", "crowd16", "crowd32", "crowd64"} <= set(names)


@pytest.mark.parametrize("n", [8, 16])
def test_crowd_swaps_without_contact_within_limits(n):
    spec = ts.load_scenario(f"crowd{n}")
    assert len(spec.robots) == n and all(t.barrier for t in spec.tasks if t.kind == "pair_avoidance")
    r = ts.simulate(spec)
    s = r.summary
    assert s["body_contacts"]["events"] == 0 and s["body_contacts"]["initial"] == 0
    assert s["body_contacts"]["min_clearance"] > 0
    assert s["saturation"]["robot_ticks"] == 0
    # commands within the wheel limits, recomputed from the logged headings
    rob = spec.robots[0]
    assert rob.max_wheel_speed is not None
    th = r.pose[:, :, 2]
    u = r.qdot
    v = np.cos(th) * u[..., 0] + np.sin(th) * u[..., 1]
    om = (-np.sin(th) * u[..., 0] + np.cos(th) * u[..., 1]) / rob.lookahead
    wheels = np.stack([v + om * rob.axle_length / 2, v - om * rob.axle_length / 2])
    assert np.abs(wheels).max() <= rob.max_wheel_speed * (1 + 1e-9)
    # per-step command change within a_max Δt (O(Δt))
    dt = spec.simulation.control_period
    dv = np.linalg.norm(np.diff(r.qdot, axis=0), axis=2)
    assert dv.max() <= 1.0 * dt * (1 + 1e-9)
    # every robot arrives (within 5 cm of its antipode) before the end
    err = np.stack([np.linalg.norm(r.task_error[name], axis=1) for name in r.task_names if name.startswith("swap")])
    assert err.shape[0] == n
    assert np.all(err[:, -1] < 0.05)


def test_crowd_command_change_halves_with_the_control_period():
    spec = ts.load_scenario("crowd8")
    jumps = {}
    for cp in (0.033, 0.0165):
        r = ts.simulate(spec.with_overrides({"simulation.control_period": cp, "simulation.dt": cp / 33}))
        assert r.summary["body_contacts"]["events"] == 0
        jumps[cp] = np.linalg.norm(np.diff(r.qdot, axis=0), axis=2).max()
    assert jumps[0.033] <= 1.0 * 0.033 * (1 + 1e-9)      # a_max Δt
    assert jumps[0.0165] <= 0.55 * jumps[0.033]          # O(Δt): halves with the period
