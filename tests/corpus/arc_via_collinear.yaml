name: arc_via_collinear
waypoints:
  - position: [0.40, -0.25, 1.05]
  - segment: arc
    via: [0.40, -0.20, 1.10]
    position: [0.40, -0.15, 1.15]
