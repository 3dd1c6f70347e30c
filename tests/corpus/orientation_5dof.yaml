name: orientation_5dof
chain: right_arm
waypoints:
  - position: [0.40, -0.25, 1.05]
    orientation: {rpy_deg: [0, 90, 0]}
