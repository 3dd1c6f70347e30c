name: unknown_key_nested
waypoints:
  - position: [0.40, -0.25, 1.05]
  - positon: [0.40, -0.20, 1.10]
