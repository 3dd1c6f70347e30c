name: axis_fingers_5dof
chain: right_arm
waypoints:
  - position: [0.45, -0.25, 1.0]
    orientation: {fingers: [1, 0, 0]}
    segment: joint
