name: quat_not_unit
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
    orientation: {quat: [1, 1, 0, 0]}
