name: negative_scale
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  torque_scale: -0.5
