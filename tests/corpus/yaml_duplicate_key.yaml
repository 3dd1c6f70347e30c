name: yaml_duplicate_key
chain: right
chain: left
waypoints:
  - position: [0.40, -0.25, 1.05]
