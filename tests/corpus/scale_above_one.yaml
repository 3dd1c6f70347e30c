name: scale_above_one
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  velocity_scale: 1.5
