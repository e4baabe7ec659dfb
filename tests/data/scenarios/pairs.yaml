# Four single integrators swap places around a point; every pair avoids the
# others (triggered pair_avoidance with `robots: all` expands to 6 tasks; the
# barrier-form `cross` over three robots is one task over its 3 pairs).
name: pairs
robots:
  - {name: A, model: single_integrator, pose: [-1.0, 0.0]}
  - {name: B, model: single_integrator, pose: [1.0, 0.0]}
  - {name: C, model: single_integrator, pose: [0.0, -1.0]}
  - {name: D, model: single_integrator, pose: [0.0, 1.0]}
tasks:
  - name: keep_apart
    kind: pair_avoidance
    robots: all
    safety_distance: 0.3
    level: 1
    trigger: {activation_distance: 0.6}
    damping: 0.01
  - name: cross
    kind: pair_avoidance
    robots: [A, C, D]
    safety_distance: 0.25
    level: 1
  - name: swap
    kind: goal
    robots: all
    targets: {A: [1.0, 0.0], B: [-1.0, 0.0], C: [0.0, 1.0], D: [0.0, -1.0]}
    level: 2
  - name: home
    kind: circle
    robots: all
    center: [0.0, 0.0]
    radius: 1.0
    level: 3
    active: {end: 2.5}
simulation:
  duration: 8.0
