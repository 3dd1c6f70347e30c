name: unknown_robot
robot: humanoidd
waypoints:
  - position: [0.40, -0.25, 1.05]
