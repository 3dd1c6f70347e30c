name: hands_with_list
hands: both
waypoints:
  - position: [0.35, -0.25, 1.05]
