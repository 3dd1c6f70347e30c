name: axis_two_axes
chain: right
waypoints:
  - position: [0.45, -0.25, 1.00]
    orientation: {fingers: [1, 0, 0], palm: [0, 0, -1]}
