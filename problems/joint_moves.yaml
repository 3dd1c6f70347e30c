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
seed: 3
