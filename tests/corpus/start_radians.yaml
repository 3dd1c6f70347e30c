name: start_radians
start:
  right_elbow_b: -1.5708
waypoints:
  - position: [0.40, -0.25, 1.05]
