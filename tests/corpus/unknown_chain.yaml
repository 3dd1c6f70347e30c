name: unknown_chain
chain: rigth
waypoints:
  - position: [0.40, -0.25, 1.05]
