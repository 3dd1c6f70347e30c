name: override_lower_degrees
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  joints:
    right_elbow_b:
      lower: -90
