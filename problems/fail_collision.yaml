# Must fail: the right hand is sent into a box standing on a table in front of the robot.
# Refused before planning (exit 1), naming the waypoint, its line and the obstacle.
name: fail_collision
chain: right
start: {right_shoulder_a: -20}      # deg; the arm out to the side, as in reach.yaml
obstacles:                          # poses in the robot base frame (m)
  - {name: table, type: box, size: [0.50, 0.80, 0.04], xyz: [0.60, 0.0, 0.78]}
  - {name: box, type: box, size: [0.12, 0.12, 0.15], xyz: [0.45, -0.20, 0.875], margin: 0.02}
waypoints:
  - position: [0.40, -0.25, 1.05]   # above the box
  - position: [0.45, -0.20, 0.90]   # inside it
seed: 1
