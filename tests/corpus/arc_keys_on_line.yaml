name: arc_keys_on_line
waypoints:
  - position: [0.40, -0.15, 1.25]
  - position: [0.40, -0.05, 1.15]
    center: [0.40, -0.15, 1.15]
