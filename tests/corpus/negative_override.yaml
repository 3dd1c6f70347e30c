name: negative_override
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  joints:
    right_elbow_a:
      velocity: -1.0
