name: seed_float
waypoints:
  - position: [0.40, -0.25, 1.05]
seed: 1.5
