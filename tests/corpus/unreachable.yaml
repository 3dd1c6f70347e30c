name: unreachable
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
  - position: [0.40, -1.60, 1.05]
