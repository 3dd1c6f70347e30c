name: axis_roll_tolerance
chain: right
waypoints:
  - position: [0.45, -0.25, 1.00]
    orientation: {palm: [0, 0, -1]}
    tolerance:
      roll_deg: 5
