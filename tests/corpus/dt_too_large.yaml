name: dt_too_large
waypoints:
  - position: [0.40, -0.25, 1.05]
simulation:
  dt: 1
