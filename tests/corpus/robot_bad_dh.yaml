name: robot_bad_dh
robot: bad_robot.yaml
waypoints:
  - position: [0.40, -0.25, 1.05]
