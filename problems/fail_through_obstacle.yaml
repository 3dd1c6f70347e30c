# Must fail: the hand's straight line across the chest passes through a ball. No motion of
# the rest of the arm can keep the margin with the hand on that line, so the plan is refused
# (exit 1) naming the segment, where along it, the hand position and the pair; a joint
# segment there (planned around the ball) or another waypoint would help.
name: fail_through_obstacle
chain: right
start: {right_shoulder_a: -20}      # deg
obstacles:
  - {name: ball, type: sphere, radius: 0.05, xyz: [0.33, -0.05, 1.10]}
waypoints:
  - position: [0.35, -0.25, 1.05]
    segment: joint
  - position: [0.30, 0.12, 1.15]    # the line goes through the ball
    segment: line
seed: 1
