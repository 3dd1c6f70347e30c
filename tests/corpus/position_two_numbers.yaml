name: position_two_numbers
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
  - position: [0.40, -0.20]
