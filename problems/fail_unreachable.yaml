# Must fail (exit code 1): the second waypoint is 1.5 m in front of the robot, far beyond
# the arm's 0.772 m reach even with the waist turning and leaning. `armplan validate` already
# refuses it, naming the waypoint and how far out of reach it is.
name: fail_unreachable
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
  - position: [1.50, -0.20, 1.20]
seed: 7
