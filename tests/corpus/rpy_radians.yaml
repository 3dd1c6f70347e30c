name: rpy_radians
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
    orientation: {rpy_deg: [0, 1.5708, 0]}
