name: hands_and_chain
hands: both
chain: right
waypoints:
  right: [{position: [0.35, -0.25, 1.05]}]
  left: [{position: [0.35, 0.25, 1.05]}]
