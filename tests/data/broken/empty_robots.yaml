# Mistake: no robots at all.
robots: []  # <-- mistake
tasks:
  - name: centroid
    kind: mean
    target: [0.5, 0.5]
    level: 1
simulation:
  duration: 5.0
