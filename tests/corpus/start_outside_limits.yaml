name: start_outside_limits
start:
  right_elbow_b: 30
waypoints:
  - position: [0.40, -0.25, 1.05]
