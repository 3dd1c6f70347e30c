name: missing_waypoints
chain: right
seed: 3
