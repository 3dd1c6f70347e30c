# Point-to-point reach: the right hand goes from its start (arm hanging, out 20 deg) to a point in
# front of the chest, in a straight line. A small complete problem; every other key has a default.
name: reach
chain: right                 # waist + right arm, 7 joints
waypoints:
  - position: [0.40, -0.25, 1.05]   # m, robot base frame (x forward, y left, z up)
    segment: line
# timing: none named, so the default: jerk-limited on the path (velocity, acceleration, jerk
# and torque limits; `method: toppra` gives the time-optimal timing without a jerk limit)
output:
  frames: 6
# The right arm starts abducted 20 deg (out to the side): from the arm hanging at home the
# path follower brings the elbow into the chest (armplan's collision check found the upper
# arm and forearm up to 53 mm inside the torso); from this start the elbow stays outside.
start: {right_shoulder_a: -20}           # deg
seed: 1
