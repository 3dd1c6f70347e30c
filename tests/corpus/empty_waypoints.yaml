name: empty_waypoints
chain: right
waypoints: []
