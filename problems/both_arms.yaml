# Both hands at once, sharing the waist: mirror-image reaches to the front, then the hands
# come together above the middle line. One waypoint list per hand, of equal length, visited
# in lockstep.
name: both_arms
hands: both
waypoints:
  right:
    - position: [0.35, -0.25, 1.05]
    - position: [0.38, -0.08, 1.20]
  left:
    - position: [0.35, 0.25, 1.05]
    - position: [0.38, 0.08, 1.20]
limits:
  velocity_scale: 0.7
timing:
  method: toppra
# Both arms start abducted 20 deg (out to the side): from the arm hanging at home the
# path follower brings the elbow into the chest (armplan's collision check found the upper
# arm and forearm up to 53 mm inside the torso); from this start the elbow stays outside.
start: {right_shoulder_a: -20, left_shoulder_a: 20}           # deg
seed: 6
