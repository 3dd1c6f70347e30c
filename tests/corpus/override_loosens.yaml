name: override_loosens
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  joints:
    right_elbow_a:
      velocity: 10.0
