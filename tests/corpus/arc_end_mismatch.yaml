name: arc_end_mismatch
waypoints:
  - position: [0.40, -0.15, 1.25]
  - segment: arc
    center: [0.40, -0.15, 1.15]
    normal: [1, 0, 0]
    angle_deg: 90
    position: [0.40, -0.05, 1.15]
