name: tolerance_mm
waypoints:
  - position: [0.40, -0.25, 1.05]
path:
  tolerance: {position: 1.0}
