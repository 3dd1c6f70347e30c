name: position_string
waypoints:
  - position: "0.40, -0.25, 1.05"
