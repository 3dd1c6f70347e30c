# The only waypoint is where the right hand hangs at home: nothing to plan.
name: single_waypoint_at_start
chain: right
waypoints:
  - position: [0.0, -0.2272725, 0.66339]
