name: section_not_mapping
waypoints:
  - position: [0.40, -0.25, 1.05]
limits: 0.5
