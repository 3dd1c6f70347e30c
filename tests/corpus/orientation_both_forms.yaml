name: orientation_both_forms
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
    orientation:
      quat: [1, 0, 0, 0]
      rpy_deg: [0, 0, 0]
