name: axis_palm_5dof_low
chain: right_arm
waypoints:
  - position: [0.45, -0.25, 1.0]
    orientation: {palm: [0, 0, -1]}
    segment: joint
