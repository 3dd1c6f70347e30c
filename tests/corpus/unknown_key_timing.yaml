name: unknown_key_timing
waypoints:
  - position: [0.40, -0.25, 1.05]
timing:
  metod: toppra
