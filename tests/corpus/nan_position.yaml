name: nan_position
waypoints:
  - position: [0.40, .nan, 1.05]
