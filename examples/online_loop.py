"""A camera-rate control loop with teamstack, as on real robots.

Three robots are driven at 30 Hz: `measure()` stands in for the camera (here a
simple single-integrator model with a little noise) and `send()` for the radio
link. Halfway through, a goal is inserted smoothly for one robot, with a TBG
gain that makes it converge at a prescribed time; the commanded velocities stay
continuous.

    python examples/online_loop.py
"""

from __future__ import annotations

import numpy as np

import teamstack as ts
from teamstack.gains import TBG, Constant
from teamstack.tasks import Circle, Goal, PairAvoidance

RATE = 30.0  # Hz
rng = np.random.default_rng(0)
positions = np.array([[-1.2, -0.9], [1.1, -0.8], [0.2, 1.1]])


def measure() -> np.ndarray:
    """The camera: positions (N, 2) [m] with 1 mm noise."""
    return positions + rng.normal(scale=1e-3, size=positions.shape)


def send(qdot: np.ndarray, dt: float) -> None:
    """The radio link; the robots move with the commanded velocities."""
    global positions
    positions = positions + dt * qdot


ctrl = ts.Controller(num_robots=3)
avoid, formation, goals = (ctrl.add_level() for _ in range(3))
ctrl.add_task(PairAvoidance(0, 1, 0.3, name="apart"), avoid, gain=Constant(1.0),
              policy="early", activation_distance=0.5, duration=0.5)
for i in range(3):
    ctrl.add_task(Circle(i, (0.0, 0.0), 0.8, name=f"circle{i}"), formation, gain=TBG(t0=0.0, tf=10.0))

dt = 1.0 / RATE
largest_change, last = 0.0, None
for k in range(int(20 * RATE) + 1):
    t = k * dt
    if k == int(10 * RATE):  # a new objective at 10 s, reached by 18 s, ramped in over 1 s
        ctrl.insert(Goal(2, (0.0, 0.8), name="goal2"), goals, t, gain=TBG(t0=t, tf=18.0), duration=1.0)
    qdot = ctrl.step(t, measure())
    send(qdot, dt)
    if last is not None:
        largest_change = max(largest_change, float(np.abs(qdot - last).max()))
    last = qdot

status = {s.name: s for s in ctrl.status()}
print(f"after 20 s: robot radii {np.round(np.linalg.norm(positions, axis=1), 3)} (circle 0.8 m)")
print(f"goal2 error {status['goal2'].error_norm:.4f} m, largest per-step velocity change {largest_change:.4f} m/s")
