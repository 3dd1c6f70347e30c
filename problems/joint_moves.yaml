# Jerk-limited joint-space moves with ruckig: the right hand visits three points in front of
# the body and returns to the first, one ruckig move per segment, passing the intermediate
# points without stopping the joints that keep their direction. No hand path is commanded
# between the points (joint segments), so only the limits are checked: the model's jerk
# limits (60-250 rad/s^3), halved here for a gentler motion.
name: joint_moves
chain: right                 # waist + right arm, 7 joints
waypoints:
  - position: [0.40, -0.25, 1.05]
    segment: joint
  - position: [0.30, -0.35, 1.20]
    segment: joint
  - position: [0.35, -0.15, 1.10]
    segment: joint
  - position: [0.40, -0.25, 1.05]
    segment: joint
limits:
  jerk_scale: 0.5
timing:
  method: ruckig
# The right arm starts abducted 20 deg (out to the side): from the arm hanging at home the
# path follower brings the elbow into the chest (armplan's collision check found the upper
# arm and forearm up to 53 mm inside the torso); from this start the elbow stays outside.
start: {right_shoulder_a: -20}           # deg
seed: 3
