name: position_element_string
waypoints:
  - position: [0.40, "a", 1.05]
