# The hand traces a 16 cm square in front of the chest and returns to its first corner, the
# corners rounded: with path.blend the hand leaves each line 3 cm before a corner and joins
# the next 3 cm after it on a curve that matches both lines' direction and curvature, so it
# does not have to stop there (summary: path.blends, how close it passes each corner).
name: square_blend
chain: right
waypoints:
  - position: [0.38, -0.30, 1.02]
    segment: joint
  - position: [0.38, -0.14, 1.02]
  - position: [0.38, -0.14, 1.18]
  - position: [0.38, -0.30, 1.18]
  - position: [0.38, -0.30, 1.02]
path:
  blend: 0.03
timing:
  method: toppra
# The right arm starts abducted 20 deg (out to the side): from the arm hanging at home the
# path follower brings the elbow into the chest (armplan's collision check found the upper
# arm and forearm up to 53 mm inside the torso); from this start the elbow stays outside.
start: {right_shoulder_a: -20}           # deg
seed: 2
