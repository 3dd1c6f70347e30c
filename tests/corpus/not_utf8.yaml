name: not_utf8
# café (latin-1)
waypoints:
  - position: [0.40, -0.25, 1.05]
