# A reach across the chest: the right hand goes to a point in front of the left side of the
# chest. Without collision avoidance the forearm passes through the torso (93 mm deep); the
# differential-IK QP's collision constraints move the elbow and the waist so that the forearm
# keeps the margin from the torso while the hand keeps its straight line.
name: cross_body
chain: right
collision: {margin: 0.01}           # m, kept by every pair of shapes (the robot's own body too)
start: {right_shoulder_a: -20}      # deg; the arm out to the side
waypoints:
  - position: [0.35, -0.25, 1.05]   # in front of the right shoulder, a joint-space move
    segment: joint
  - position: [0.30, 0.12, 1.15]    # across, in front of the left side of the chest
    segment: line
timing:
  method: toppra
seed: 1
