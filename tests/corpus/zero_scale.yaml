name: zero_scale
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  acceleration_scale: 0
