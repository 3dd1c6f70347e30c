name: literal_typo
waypoints:
  - position: [0.40, -0.25, 1.05]
timing:
  method: topra
