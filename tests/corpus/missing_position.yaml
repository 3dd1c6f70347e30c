name: missing_position
waypoints:
  - position: [0.40, -0.25, 1.05]
  - segment: line
