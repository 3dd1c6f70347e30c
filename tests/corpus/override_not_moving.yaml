name: override_not_moving
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
limits:
  joints:
    left_elbow_a: {velocity: 1.0}
