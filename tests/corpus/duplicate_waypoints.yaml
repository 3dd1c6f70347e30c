name: duplicate_waypoints
waypoints:
  - position: [0.40, -0.25, 1.05]
  - position: [0.40, -0.20, 1.10]
  - position: [0.40, -0.20, 1.10]
