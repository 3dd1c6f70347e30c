name: start_unknown_joint
start:
  rigth_elbow_b: -30
waypoints:
  - position: [0.40, -0.25, 1.05]
