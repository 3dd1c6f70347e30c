name: axis_zero_direction
chain: right_arm
waypoints:
  - position: [0.45, -0.25, 1.20]
    orientation:
      palm: [0, 0, 0]
