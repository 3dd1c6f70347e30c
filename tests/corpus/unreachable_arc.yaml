# The arc's end point is in reach but its far side is not (arm only: the waist stays still).
name: unreachable_arc
chain: right_arm
waypoints:
  - position: [0.40, -0.25, 1.05]
  - segment: arc
    center: [0.90, -0.25, 1.05]
    normal: [0, 0, 1]
    angle_deg: 360
