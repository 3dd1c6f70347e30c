name: arc_missing_params
waypoints:
  - position: [0.40, -0.15, 1.25]
  - segment: arc
    center: [0.40, -0.15, 1.15]
